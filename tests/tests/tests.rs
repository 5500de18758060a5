//! End-to-end tests of waymark across crates, one binary (ripgrep's layout).
//!
//! Modules:
//! - `calibrate`: `waymark calibrate` on rendered chessboard photos of a known camera,
//!   and the folders it refuses (feature `opencv`).
//! - `demo`: the simulated walk from "take me to room 104" to arrival, and its safety.
//! - `follow`: the robot's pure pursuit on the marker poses within the paper's 10 cm
//!   cross-track RMS, on the demo and the Willow Garage office.
//! - `guide`: spoken conversations through `waymark guide`'s loop (PocketSphinx in,
//!   espeak-ng out): to arrival, every prompt recognised back; rejection; barge-in; bad
//!   input (features `pocketsphinx` and `espeak`).
//! - `plan`: `waymark plan` on real public maps (skips without `../shared/data`).
//! - `mapping`: the simulated mapping run (`waymark map --sim`) on both sites: survey,
//!   maps, the paper's evaluation, the pose graph against the chain, bad arguments.
//! - `placement`: marker placement on the demo building: outputs, 100 % coverage by a
//!   brute-force line of sight, `bound ≤ better ≤ paper`, bad input, the sweep.
//! - `rendered`: the plan's coverage re-checked by rendering the camera at points along
//!   every edge and running OpenCV's detector (feature `opencv`).
//! - `rig`: the rig's hardware-in-the-loop simulation (`packaging/rig-sim.toml`: rendered
//!   camera, OpenCV detector and tracker, the serial turret driver on the firmware
//!   emulator's pseudo-terminal, PocketSphinx, espeak-ng, real time): a spoken
//!   conversation to arrival, a camera stall and a vanished turret port mid-walk
//!   (features `opencv`, `pocketsphinx`, `espeak`).
//! - `sites`: a building that is not the demo (the Willow Garage office with its
//!   destinations file), prepared once for the tests that walk through it.
//! - `survey`: the live mapping survey (`waymark map --survey`) on rendered frames through
//!   OpenCV's detector, with the operator's marker switches, mapped and judged against the
//!   truth; the command on the rig-sim, ended by the operator; its recording rebuilt, a torn
//!   last line skipped (feature `opencv`).
//! - `store`: the versions of a site in the map store through `waymark publish`, `sites`
//!   and `rollback`, a publisher who raced another told, what `guide --map` loads.
//! - `speech`: every new voice command from a WAV; speech of the held-out evaluation set
//!   from outside the grammar never moves the wearer; a conversation scored from
//!   recordings (feature `pocketsphinx`).

#[cfg(feature = "opencv")]
mod calibrate;
mod demo;
mod follow;
#[cfg(all(feature = "pocketsphinx", feature = "espeak"))]
mod guide;
mod mapping;
mod placement;
mod plan;
#[cfg(feature = "opencv")]
mod rendered;
#[cfg(all(feature = "opencv", feature = "pocketsphinx", feature = "espeak"))]
mod rig;
mod sites;
#[cfg(feature = "pocketsphinx")]
mod speech;
mod store;
#[cfg(feature = "opencv")]
mod survey;
