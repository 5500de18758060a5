//! The laser scanner: one 2D range scan per call, from the mapping robot's Hokuyo
//! URG-04LX or from the simulated world.
//!
//! A [`LaserScan`] lists its beams **right to left** (anticlockwise seen from above),
//! beam `i` pointing at `angle_min_rad + i * angle_increment_rad` in the laser's frame
//! (angle 0 = forward, x forward, y left). A range is `NaN` when the beam got no usable
//! echo (the scanner's error codes, drop-outs) and `INFINITY` when the target is beyond
//! `range_max_m`.
//!
//! Backends, picked by [`LaserConfig`]:
//!
//! | `backend` | what | where |
//! |---|---|---|
//! | `hokuyo` | SCIP 2.0 driver for the URG-04LX over a serial port (USB CDC) | [`hokuyo`] |
//! | `sim` | ray casting against the ground-truth grid of the simulated world | [`sim`] |
//! | `carmen` | replay of a CARMEN log (`FLASER`/`ROBOTLASER1`, poses corrected) | [`carmen`] |

pub mod carmen;
pub mod conformance;
pub mod hokuyo;
pub mod sim;

use std::f64::consts::PI;

use serde::{Deserialize, Serialize};

pub use carmen::{CarmenLaser, CarmenLaserConfig};
pub use hokuyo::{HokuyoConfig, HokuyoLaser};
pub use sim::{SimLaser, SimLaserConfig};

use crate::open::OpenContext;

/// One 2D range scan.
#[derive(Clone, Debug, PartialEq)]
pub struct LaserScan {
    /// When the scan was measured, seconds (the backend's clock: the run's clock for
    /// `sim`, host monotonic time since the driver was opened for `hokuyo`).
    pub stamp_s: f64,
    /// The angle of the first (rightmost) beam, radians, anticlockwise from forward.
    pub angle_min_rad: f64,
    /// The angle between neighbouring beams, radians (positive: right to left).
    pub angle_increment_rad: f64,
    /// One range per beam, metres; `NaN` = no echo or an error code, `INFINITY` =
    /// beyond `range_max_m`.
    pub ranges_m: Vec<f32>,
    /// The shortest range the scanner measures, metres.
    pub range_min_m: f32,
    /// The longest range the scanner measures, metres.
    pub range_max_m: f32,
}

impl LaserScan {
    /// The direction of beam `i`, radians in the laser frame.
    pub fn angle_rad(&self, i: usize) -> f64 {
        self.angle_min_rad + i as f64 * self.angle_increment_rad
    }

    /// The direction of the last (leftmost) beam, radians.
    pub fn angle_max_rad(&self) -> f64 {
        self.angle_rad(self.ranges_m.len().saturating_sub(1))
    }
}

/// What a scanner is and what it measures (plain data).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LaserInfo {
    /// Vendor, as the device reports it (`VEND`), or `"waymark"` for the sim.
    pub vendor: String,
    /// Product or model (`PROD` / `MODL`), e.g. `"URG-04LX"`.
    pub model: String,
    /// Firmware version (`FIRM`), empty when unknown.
    pub firmware: String,
    /// Serial number (`SERI`), empty when unknown.
    pub serial: String,
    /// The shortest measurable range, metres.
    pub range_min_m: f32,
    /// The longest measurable range, metres.
    pub range_max_m: f32,
    /// The direction of the first (rightmost) beam of a scan, radians.
    pub angle_min_rad: f64,
    /// The angle between neighbouring beams, radians.
    pub angle_increment_rad: f64,
    /// Beams per scan.
    pub beam_count: usize,
    /// Scans per second the scanner produces.
    pub scan_rate_hz: f64,
}

impl LaserInfo {
    /// The URG-04LX as its data sheet (and `PP`) describes it: 20 mm – 5.6 m, steps
    /// 44 … 725 of 1024 per turn with step 384 forward (682 beams of 0.352°, 240°),
    /// 600 rpm (10 Hz).
    pub fn urg_04lx() -> Self {
        let increment = 2.0 * PI / 1024.0;
        Self {
            vendor: "Hokuyo Automatic Co., Ltd.".to_owned(),
            model: "URG-04LX".to_owned(),
            firmware: String::new(),
            serial: String::new(),
            range_min_m: 0.02,
            range_max_m: 5.6,
            angle_min_rad: (44.0 - 384.0) * increment,
            angle_increment_rad: increment,
            beam_count: 682,
            scan_rate_hz: 10.0,
        }
    }
}

/// A source of 2D range scans.
///
/// Object-safe and `Send`, so the mapping loop can hold a `Box<dyn Laser>` and move it
/// to a worker thread.
pub trait Laser: Send {
    /// The backend's name, for logs (`"hokuyo"`, `"sim"`).
    fn name(&self) -> &str;

    /// Measures (or waits for) the next scan. Real scanners block for up to their
    /// configured deadline.
    fn scan(&mut self) -> Result<LaserScan, LaserError>;

    /// What the scanner is and what it measures.
    fn info(&self) -> &LaserInfo;

    /// Reopens the device after [`LaserError::Disconnected`] (or any error that left it
    /// in an unknown state) and redoes the handshake. Backends without a device do
    /// nothing.
    fn reconnect(&mut self) -> Result<(), LaserError> {
        Ok(())
    }
}

/// Why a laser failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LaserError {
    /// The configuration cannot work (zero baud rate, a sim backend without a simulated
    /// world, a scan range the scanner does not have …). Retrying does not help: fix the
    /// configuration.
    #[error("invalid laser configuration: {reason}")]
    InvalidConfig {
        /// What is wrong.
        reason: String,
    },
    /// The serial port could not be opened (missing, busy, no permission). Retrying
    /// helps once the device is plugged in (or released by another program).
    #[error("cannot open the laser's serial port {port}")]
    Open {
        /// The port's path.
        port: String,
        /// What the operating system said.
        #[source]
        source: serialport::Error,
    },
    /// The device stopped answering within the deadline (`what` was pending). Retrying
    /// may help; if it keeps happening, [`Laser::reconnect`].
    #[error("the laser did not answer {what} within {waited_ms} ms")]
    Timeout {
        /// The command or part of the reply that was awaited.
        what: String,
        /// How long the driver waited, milliseconds.
        waited_ms: u64,
    },
    /// A line of the reply failed its checksum (a transmission error). The rest of the
    /// reply was discarded; retrying the scan helps.
    #[error("checksum error in the laser's reply to {command}: line {line:?}")]
    Checksum {
        /// The command whose reply was corrupt.
        command: String,
        /// The corrupt line (lossily decoded).
        line: String,
    },
    /// The device answered with an error status (`status` is not `00`/`99`, or `02` for
    /// laser-on). Retrying rarely helps: the scanner is in a wrong state or faulty
    /// (status `50`+ are hardware errors); [`Laser::reconnect`] resets it.
    #[error("the laser answered {command} with error status {status:?}")]
    Status {
        /// The command that failed.
        command: String,
        /// The two status characters.
        status: String,
    },
    /// The reply did not follow SCIP 2.0 (wrong length, bad parameter, truncated data).
    /// Retrying the scan usually helps after line noise; persistent errors mean the
    /// device is not a SCIP 2.0 scanner.
    #[error("malformed laser reply to {command}: {reason}")]
    Protocol {
        /// The command whose reply was malformed.
        command: String,
        /// What was wrong.
        reason: String,
    },
    /// The serial port vanished (unplugged, the device reset, the pseudo-terminal's
    /// other side closed). Retrying the scan does not help; [`Laser::reconnect`] once
    /// the device is back.
    #[error("the laser's serial port {port} disconnected")]
    Disconnected {
        /// The port's path.
        port: String,
        /// The I/O error that showed it.
        #[source]
        source: std::io::Error,
    },
    /// A recorded log cannot be replayed (missing, unreadable, corrupt gzip, no scans).
    /// Retrying does not help: fix the file or the path.
    #[error("cannot replay the laser log ({reason}): {path}")]
    Replay {
        /// The log's path.
        path: String,
        /// What is wrong.
        reason: String,
        /// The I/O error behind it (a missing file, a corrupt gzip stream).
        #[source]
        source: Option<std::io::Error>,
    },
    /// A replayed log has no more scans. [`Laser::reconnect`] rewinds it.
    #[error("the laser log {path} has ended after {scans} scans")]
    EndOfLog {
        /// The log's path.
        path: String,
        /// Scans in the log.
        scans: usize,
    },
    /// Any other I/O error on the port. Retrying may help.
    #[error("I/O error on the laser's serial port {port}")]
    Io {
        /// The port's path.
        port: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
}

impl LaserError {
    /// True for errors after which the next [`Laser::scan`] may well succeed without a
    /// reconnect (a checksum error, a timeout, a malformed reply).
    pub fn is_transient(&self) -> bool {
        matches!(
            self,
            Self::Checksum { .. } | Self::Timeout { .. } | Self::Protocol { .. } | Self::Io { .. }
        )
    }
}

/// Picks and configures a laser backend: `[laser] backend = "hokuyo"`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "backend", rename_all = "snake_case", deny_unknown_fields)]
pub enum LaserConfig {
    /// The Hokuyo URG-04LX over a serial port (SCIP 2.0).
    Hokuyo(HokuyoConfig),
    /// The simulated laser (always available).
    Sim(SimLaserConfig),
    /// A CARMEN log replayed (always available).
    Carmen(CarmenLaserConfig),
}

impl Default for LaserConfig {
    fn default() -> Self {
        Self::Sim(SimLaserConfig::default())
    }
}

impl LaserConfig {
    /// The backend's name in the config.
    pub fn backend(&self) -> &'static str {
        match self {
            Self::Hokuyo(_) => "hokuyo",
            Self::Sim(_) => "sim",
            Self::Carmen(_) => "carmen",
        }
    }

    /// Opens the configured backend. The sim backend needs the simulated world and body
    /// (`ctx.sim`); the hokuyo backend ignores the context, opens the port and does the
    /// handshake; the carmen backend reads and parses the log.
    pub fn open(&self, ctx: &OpenContext<'_>) -> Result<Box<dyn Laser>, LaserError> {
        match self {
            Self::Hokuyo(config) => Ok(Box::new(HokuyoLaser::open(config.clone())?)),
            Self::Sim(config) => {
                let sim = ctx
                    .require_sim("laser", "sim")
                    .map_err(|reason| LaserError::InvalidConfig { reason })?;
                Ok(Box::new(SimLaser::new(sim.clone(), config.clone())?))
            }
            Self::Carmen(config) => Ok(Box::new(CarmenLaser::open(config.clone())?)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urg_04lx_geometry() {
        let i = LaserInfo::urg_04lx();
        assert_eq!(i.beam_count, 682);
        assert!((i.angle_increment_rad.to_degrees() - 0.3515625).abs() < 1e-9);
        let span = (i.beam_count - 1) as f64 * i.angle_increment_rad;
        assert!(
            (span.to_degrees() - 239.414).abs() < 0.001,
            "{}",
            span.to_degrees()
        );
        assert!((i.angle_min_rad.to_degrees() + 119.53).abs() < 0.01);
    }

    #[test]
    fn sim_needs_the_world() {
        let err = LaserConfig::default()
            .open(&OpenContext::default())
            .err()
            .expect("opened");
        assert!(matches!(err, LaserError::InvalidConfig { .. }));
        let sim = crate::sim::SimContext::demo();
        let mut l = LaserConfig::default()
            .open(&OpenContext::sim(&sim))
            .unwrap();
        assert_eq!(l.name(), "sim");
        conformance::laser_conformance(l.as_mut(), 3);
    }

    #[test]
    fn config_reads_from_toml_like_json() {
        let c: LaserConfig =
            serde_json::from_str(r#"{"backend":"hokuyo","port":"/dev/ttyACM0"}"#).unwrap();
        let LaserConfig::Hokuyo(h) = c else {
            panic!("not hokuyo")
        };
        assert_eq!(h.port, "/dev/ttyACM0");
        assert_eq!(h.baud, HokuyoConfig::default().baud);
        let c: LaserConfig = serde_json::from_str(r#"{"backend":"sim","seed":7}"#).unwrap();
        let LaserConfig::Sim(s) = c else {
            panic!("not sim")
        };
        assert_eq!(s.seed, 7);
    }

    #[test]
    fn a_missing_port_is_an_open_error() {
        let c = LaserConfig::Hokuyo(HokuyoConfig {
            port: "/dev/waymark-no-such-port".to_owned(),
            ..HokuyoConfig::default()
        });
        let err = c.open(&OpenContext::default()).err().expect("opened");
        assert!(matches!(err, LaserError::Open { .. }), "{err:?}");
        assert!(err.to_string().ends_with("/dev/waymark-no-such-port"));
    }
}
