//! End-to-end tests of waymark across crates, one binary (ripgrep's layout).
//!
//! Modules:
//! - `demo`: the simulated walk from "take me to room 104" to arrival, and its safety.
//! - `plan`: `waymark plan` on real public maps (skips without `../shared/data`).

mod demo;
mod plan;
