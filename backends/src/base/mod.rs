//! The mapping robot's drive base: velocity commands in, odometry out.
//!
//! A differential-drive base takes a forward speed and a turn rate and reports where its
//! wheels say it is ([`Odometry`], in its own odometry frame, which drifts; the marker
//! poses correct it). The paper's path-following check drives it along a planned route
//! with a pure pursuit follower (`waymark follow`).
//!
//! Backends, picked by [`BaseConfig`]:
//!
//! | `backend` | what | where |
//! |---|---|---|
//! | `sim` | a differential drive moving the simulated body, with acceleration limits and odometry that drifts | [`sim`] |
//! | `serial` | a base controller on a serial port, speaking the line protocol of [`serial`] | [`serial`] |

pub mod serial;
pub mod sim;

use serde::{Deserialize, Serialize};
use waymark_maps::pose::Pose2;

pub use serial::{SerialBase, SerialBaseConfig};
pub use sim::{SimBase, SimBaseConfig};

use crate::open::OpenContext;

/// Where the wheels say the base is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Odometry {
    /// The pose in the odometry frame (where the base started, for `sim`; the
    /// controller's power-on pose, for `serial`).
    pub pose: Pose2,
    /// When it was measured, seconds on the run's clock (`sim`) or host monotonic time
    /// since the driver was opened (`serial`).
    pub stamp_s: f64,
}

/// A drive base.
///
/// Object-safe and `Send`. Commands return at once; the base holds a command until the
/// next one (a serial controller stops by itself when commands stop coming).
pub trait Base: Send {
    /// The backend's name, for logs.
    fn name(&self) -> &str;

    /// Drive at `v_m_s` forward (negative: backwards) turning at `omega_rad_s`
    /// (counter-clockwise positive). Non-finite values are
    /// [`BaseError::InvalidCommand`]; values past the base's limits are clamped to them.
    fn command(&mut self, v_m_s: f64, omega_rad_s: f64) -> Result<(), BaseError>;

    /// The newest odometry, as of `now_s` on the run's clock (the sim base moves the
    /// simulated body up to `now_s`; a serial base reads what has arrived).
    fn odometry(&mut self, now_s: f64) -> Result<Odometry, BaseError>;

    /// Stops at once.
    fn stop(&mut self) -> Result<(), BaseError> {
        self.command(0.0, 0.0)
    }
}

/// Why a base failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BaseError {
    /// The configuration cannot work. Retrying does not help: fix it.
    #[error("invalid base configuration: {reason}")]
    InvalidConfig {
        /// What is wrong.
        reason: String,
    },
    /// A command that is not a number. Nothing was sent.
    #[error("invalid base command: {reason}")]
    InvalidCommand {
        /// What is wrong.
        reason: String,
    },
    /// The serial port cannot be opened (missing, busy, no permission).
    #[error("cannot open the base's serial port {port}")]
    Open {
        /// The port's path.
        port: String,
        /// What the operating system said.
        #[source]
        source: serialport::Error,
    },
    /// No odometry report for `waited_ms`: the controller is off, crashed, or on
    /// another port.
    #[error("the base sent no odometry for {waited_ms} ms")]
    Timeout {
        /// How long, milliseconds.
        waited_ms: u64,
    },
    /// The serial port vanished (unplugged, reset).
    #[error("the base's serial port disconnected: {port}")]
    Disconnected {
        /// The port's path.
        port: String,
        /// The I/O error that showed it.
        #[source]
        source: std::io::Error,
    },
    /// Another I/O error on the port.
    #[error("I/O error on the base's serial port {port}")]
    Io {
        /// The port's path.
        port: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
}

/// Picks and configures a base: `[base] backend = "sim"`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "backend", rename_all = "snake_case", deny_unknown_fields)]
pub enum BaseConfig {
    /// The simulated differential drive (always available).
    Sim(SimBaseConfig),
    /// A base controller on a serial port.
    Serial(SerialBaseConfig),
}

impl Default for BaseConfig {
    fn default() -> Self {
        Self::Sim(SimBaseConfig::default())
    }
}

impl BaseConfig {
    /// The backend's name in the config.
    pub fn backend(&self) -> &'static str {
        match self {
            Self::Sim(_) => "sim",
            Self::Serial(_) => "serial",
        }
    }

    /// Opens the base. The sim base moves the simulated body (`ctx.sim`).
    pub fn open(&self, ctx: &OpenContext<'_>) -> Result<Box<dyn Base>, BaseError> {
        match self {
            Self::Sim(c) => {
                let sim = ctx
                    .require_sim("base", "sim")
                    .map_err(|reason| BaseError::InvalidConfig { reason })?;
                Ok(Box::new(SimBase::new(sim.clone(), c.clone())?))
            }
            Self::Serial(c) => Ok(Box::new(SerialBase::open(c.clone())?)),
        }
    }
}

/// Checks a command: finite numbers.
pub(crate) fn check_command(v_m_s: f64, omega_rad_s: f64) -> Result<(), BaseError> {
    if v_m_s.is_finite() && omega_rad_s.is_finite() {
        Ok(())
    } else {
        Err(BaseError::InvalidCommand {
            reason: format!("speed {v_m_s} m/s and turn rate {omega_rad_s} rad/s must be numbers"),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::SimContext;

    #[test]
    fn config_reads_and_sim_needs_the_world() {
        let c: BaseConfig =
            serde_json::from_str(r#"{"backend":"serial","port":"/dev/x"}"#).unwrap();
        assert_eq!(c.backend(), "serial");
        let err = serde_json::from_str::<BaseConfig>(r#"{"backend":"sim","speed":1}"#).unwrap_err();
        assert!(err.to_string().contains("speed"), "{err}");
        let err = BaseConfig::default()
            .open(&OpenContext::default())
            .err()
            .unwrap();
        assert!(err.to_string().contains("simulated world"), "{err}");
        let sim = SimContext::demo();
        let mut b = BaseConfig::default().open(&OpenContext::sim(&sim)).unwrap();
        assert!(matches!(
            b.command(f64::NAN, 0.0),
            Err(BaseError::InvalidCommand { .. })
        ));
        let err = BaseConfig::Serial(SerialBaseConfig {
            port: "/nonexistent/tty".into(),
            ..SerialBaseConfig::default()
        })
        .open(&OpenContext::default())
        .err()
        .unwrap();
        assert!(matches!(err, BaseError::Open { .. }), "{err:?}");
    }
}
