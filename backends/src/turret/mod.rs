//! The camera turret on the helmet: a pan-tilt pair of servos that keeps a marker cuboid
//! in view, driven over a serial port (the paper's Arduino firmware) or simulated.
//!
//! # Angles and conventions
//!
//! Inside waymark every angle is in **radians**. `pan_rad` is measured counter-clockwise
//! (seen from above) from the base's x axis (forward), exactly as in
//! [`waymark_maps::pose::turret_from_camera`]; `tilt_rad` is positive looking up.
//!
//! The firmware speaks **degrees in its own convention**, converted in one place each:
//!
//! | quantity | firmware | waymark | function |
//! |---|---|---|---|
//! | pan | 10° … 350°, **180° = straight ahead**, increasing counter-clockwise | `pan_rad = (deg − 180°)` in radians, reachable −170° … +170° | [`firmware_pan_deg`], [`pan_rad_from_firmware`] |
//! | tilt | −70° … 90°, 0° = level, up positive | the same angle in radians | [`firmware_tilt_deg`], [`tilt_rad_from_firmware`] |
//! | pan servo | raw 100 … 3980 for 10° … 350° (linear) | — | [`pan_raw_from_deg`], [`pan_deg_from_raw`] |
//! | tilt servo | raw 1248 … 3072 for −70° … 90° (linear) | — | [`tilt_raw_from_deg`], [`tilt_deg_from_raw`] |
//!
//! So the 20° straight *behind* the wearer (pan beyond ±170°) cannot be reached: the
//! servo has a mechanical gap there.
//!
//! # Limits ([`limit_pan_deg`], [`limit_tilt_deg`])
//!
//! As in the paper, a pan target is first wrapped modulo 360° into 0° … 360°; the pan
//! servo is a linear axis from 10° to 350° that can never pass through the gap, so a
//! target across the gap is reached **the long way round**: with the pan at 350°, the
//! input 370° becomes 10° and the turret turns 340° back through 180° (straight ahead).
//! A target that wraps into the gap itself (350° … 10° exclusive) goes to the nearer
//! limit. Tilt is clamped to −70° … 90°.
//!
//! # Dynamics ([`FirmwareModel`])
//!
//! Both the sim backend and the tests' emulated firmware run the one model of the
//! firmware: a proportional controller per axis (the paper's PID with `Kp = 0.7`,
//! `Ki = Kd = 0`), ticking at `control_rate_hz` (50 Hz): each tick the axis moves by
//! `Kp · error`, at most `max_speed_deg_s / control_rate_hz` (the servo's top speed).
//! A 90° step settles within 1° in about 0.33 s; the 340° long way takes about 1.2 s.
//!
//! Backends, picked by [`TurretConfig`]:
//!
//! | `backend` | what | where |
//! |---|---|---|
//! | `serial` | the paper's firmware over a serial port (`<pan>,<tilt>;`) | [`serial`] |
//! | `sim` | the firmware model in the run's simulated time | [`sim`] |
//!
//! [`firmware`] emulates the firmware on a pseudo-terminal, for the tests and for the
//! rig's hardware-in-the-loop simulation (`serial` with `emulator = true`).

pub mod conformance;
pub mod firmware;
pub mod serial;
pub mod sim;

use serde::{Deserialize, Serialize};

pub use serial::{SerialTurret, SerialTurretConfig};
pub use sim::{SimTurret, SimTurretConfig};

use crate::open::OpenContext;

/// The firmware's pan that points straight ahead, degrees.
pub const PAN_FORWARD_DEG: f64 = 180.0;
/// The lowest firmware pan, degrees.
pub const PAN_MIN_DEG: f64 = 10.0;
/// The highest firmware pan, degrees.
pub const PAN_MAX_DEG: f64 = 350.0;
/// The lowest tilt (looking down), degrees.
pub const TILT_MIN_DEG: f64 = -70.0;
/// The highest tilt (looking up), degrees.
pub const TILT_MAX_DEG: f64 = 90.0;
/// The pan servo's raw value at [`PAN_MIN_DEG`].
pub const PAN_RAW_MIN: f64 = 100.0;
/// The pan servo's raw value at [`PAN_MAX_DEG`].
pub const PAN_RAW_MAX: f64 = 3980.0;
/// The tilt servo's raw value at [`TILT_MIN_DEG`].
pub const TILT_RAW_MIN: f64 = 1248.0;
/// The tilt servo's raw value at [`TILT_MAX_DEG`].
pub const TILT_RAW_MAX: f64 = 3072.0;
/// The firmware pan a reset returns to, degrees (straight ahead).
pub const HOME_PAN_DEG: f64 = PAN_FORWARD_DEG;
/// The tilt a reset returns to, degrees (level).
pub const HOME_TILT_DEG: f64 = 0.0;

/// The firmware pan (degrees, 180° = ahead) for waymark's `pan_rad`, **before** the
/// limits: `180° + pan`. Feed it to [`limit_pan_deg`].
pub fn firmware_pan_deg(pan_rad: f64) -> f64 {
    PAN_FORWARD_DEG + pan_rad.to_degrees()
}

/// Waymark's `pan_rad` for a firmware pan in degrees: `(deg − 180°)` in radians, so
/// the firmware's 10° … 350° is −170° … +170°.
pub fn pan_rad_from_firmware(pan_deg: f64) -> f64 {
    (pan_deg - PAN_FORWARD_DEG).to_radians()
}

/// The firmware tilt (degrees) for waymark's `tilt_rad` (same convention).
pub fn firmware_tilt_deg(tilt_rad: f64) -> f64 {
    tilt_rad.to_degrees()
}

/// Waymark's `tilt_rad` for a firmware tilt in degrees.
pub fn tilt_rad_from_firmware(tilt_deg: f64) -> f64 {
    tilt_deg.to_radians()
}

/// The pan servo's raw value for a (limited) firmware pan: 10° … 350° → 100 … 3980.
pub fn pan_raw_from_deg(pan_deg: f64) -> f64 {
    PAN_RAW_MIN
        + (pan_deg - PAN_MIN_DEG) * (PAN_RAW_MAX - PAN_RAW_MIN) / (PAN_MAX_DEG - PAN_MIN_DEG)
}

/// The firmware pan for a raw pan servo value (inverse of [`pan_raw_from_deg`]).
pub fn pan_deg_from_raw(raw: f64) -> f64 {
    PAN_MIN_DEG + (raw - PAN_RAW_MIN) * (PAN_MAX_DEG - PAN_MIN_DEG) / (PAN_RAW_MAX - PAN_RAW_MIN)
}

/// The tilt servo's raw value for a (limited) tilt: −70° … 90° → 1248 … 3072.
pub fn tilt_raw_from_deg(tilt_deg: f64) -> f64 {
    TILT_RAW_MIN
        + (tilt_deg - TILT_MIN_DEG) * (TILT_RAW_MAX - TILT_RAW_MIN) / (TILT_MAX_DEG - TILT_MIN_DEG)
}

/// The tilt for a raw tilt servo value (inverse of [`tilt_raw_from_deg`]).
pub fn tilt_deg_from_raw(raw: f64) -> f64 {
    TILT_MIN_DEG
        + (raw - TILT_RAW_MIN) * (TILT_MAX_DEG - TILT_MIN_DEG) / (TILT_RAW_MAX - TILT_RAW_MIN)
}

/// Where the pan servo goes for a firmware pan target (any number of degrees): wrapped
/// modulo 360° into 0° … 360°, then, if it falls in the gap (350° … 10°), moved to the
/// nearer limit. The servo then moves linearly to the result, so a target across the gap
/// is reached the long way round (350° → 370° becomes 10°, 340° back). Not finite:
/// `None`.
pub fn limit_pan_deg(target_deg: f64) -> Option<f64> {
    if !target_deg.is_finite() {
        return None;
    }
    let wrapped = target_deg.rem_euclid(360.0);
    Some(if wrapped > PAN_MAX_DEG {
        if wrapped - PAN_MAX_DEG <= 360.0 + PAN_MIN_DEG - wrapped {
            PAN_MAX_DEG
        } else {
            PAN_MIN_DEG
        }
    } else if wrapped < PAN_MIN_DEG {
        if PAN_MIN_DEG - wrapped <= wrapped + 360.0 - PAN_MAX_DEG {
            PAN_MIN_DEG
        } else {
            PAN_MAX_DEG
        }
    } else {
        wrapped
    })
}

/// The tilt target clamped to −70° … 90°. Not finite: `None`.
pub fn limit_tilt_deg(target_deg: f64) -> Option<f64> {
    target_deg
        .is_finite()
        .then(|| target_deg.clamp(TILT_MIN_DEG, TILT_MAX_DEG))
}

/// The firmware's controller settings (plain data; the defaults are the paper's).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Dynamics {
    /// Proportional gain per control tick (default 0.7, the paper's best; `Ki = Kd = 0`).
    pub kp: f64,
    /// Control ticks per second (default 50).
    pub control_rate_hz: f64,
    /// The servos' top speed, degrees per second (default 300, a Dynamixel MX class
    /// servo): the largest step of one tick is `max_speed_deg_s / control_rate_hz`.
    pub max_speed_deg_s: f64,
}

impl Default for Dynamics {
    fn default() -> Self {
        Self {
            kp: 0.7,
            control_rate_hz: 50.0,
            max_speed_deg_s: 300.0,
        }
    }
}

impl Dynamics {
    /// Checks that the settings can work.
    pub fn validate(&self) -> Result<(), TurretError> {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if positive(self.kp)
            && self.kp <= 1.0
            && positive(self.control_rate_hz)
            && positive(self.max_speed_deg_s)
        {
            Ok(())
        } else {
            Err(TurretError::InvalidConfig {
                reason: format!(
                    "kp must be in (0, 1], control_rate_hz and max_speed_deg_s > 0 (got {self:?})"
                ),
            })
        }
    }

    /// The control period, seconds.
    pub fn tick_s(&self) -> f64 {
        1.0 / self.control_rate_hz
    }

    /// The largest step of one tick, degrees.
    pub fn max_step_deg(&self) -> f64 {
        self.max_speed_deg_s / self.control_rate_hz
    }
}

/// One proportional control tick of one axis: the new position after moving from
/// `current_deg` towards `target_deg` by `kp · error`, at most `max_step_deg`.
pub fn p_step(current_deg: f64, target_deg: f64, kp: f64, max_step_deg: f64) -> f64 {
    let u = (kp * (target_deg - current_deg)).clamp(-max_step_deg, max_step_deg);
    current_deg + u
}

/// The model of waymark's turret firmware, in firmware degrees: the targets, the limit
/// logic and the P-controller. The sim backend and the tests' emulated firmware both run
/// it (one implementation).
#[derive(Clone, Debug, PartialEq)]
pub struct FirmwareModel {
    /// The controller settings.
    pub dynamics: Dynamics,
    /// Current pan, firmware degrees.
    pub pan_deg: f64,
    /// Current tilt, degrees.
    pub tilt_deg: f64,
    /// Pan target (limited), firmware degrees.
    pub target_pan_deg: f64,
    /// Tilt target (limited), degrees.
    pub target_tilt_deg: f64,
    /// True while a jump is under way: the pan moves at full servo speed, without the
    /// P-controller's slow approach.
    pub jumping: bool,
}

impl FirmwareModel {
    /// The firmware just powered on: at home, at rest.
    pub fn new(dynamics: Dynamics) -> Self {
        Self {
            dynamics,
            pan_deg: HOME_PAN_DEG,
            tilt_deg: HOME_TILT_DEG,
            target_pan_deg: HOME_PAN_DEG,
            target_tilt_deg: HOME_TILT_DEG,
            jumping: false,
        }
    }

    /// A `<pan>,<tilt>;` command: new targets through the limits. Non-finite values are
    /// ignored (the firmware keeps its targets) and `false` is returned.
    pub fn command(&mut self, pan_deg: f64, tilt_deg: f64) -> bool {
        match (limit_pan_deg(pan_deg), limit_tilt_deg(tilt_deg)) {
            (Some(p), Some(t)) => {
                self.target_pan_deg = p;
                self.target_tilt_deg = t;
                self.jumping = false;
                true
            }
            _ => false,
        }
    }

    /// A `J<pan>;` command: the pan goes to the (limited) target at full speed; the tilt
    /// target is kept.
    pub fn jump_pan(&mut self, pan_deg: f64) -> bool {
        match limit_pan_deg(pan_deg) {
            Some(p) => {
                self.target_pan_deg = p;
                self.jumping = true;
                true
            }
            None => false,
        }
    }

    /// An `R;` command: both targets back home (180°, 0°), approached by the controller.
    pub fn reset(&mut self) {
        self.target_pan_deg = HOME_PAN_DEG;
        self.target_tilt_deg = HOME_TILT_DEG;
        self.jumping = false;
    }

    /// One control tick.
    pub fn tick(&mut self) {
        let max = self.dynamics.max_step_deg();
        if self.jumping {
            let e = self.target_pan_deg - self.pan_deg;
            if e.abs() <= max {
                self.pan_deg = self.target_pan_deg;
                self.jumping = false;
            } else {
                self.pan_deg += max.copysign(e);
            }
        } else {
            self.pan_deg = p_step(self.pan_deg, self.target_pan_deg, self.dynamics.kp, max);
        }
        self.tilt_deg = p_step(self.tilt_deg, self.target_tilt_deg, self.dynamics.kp, max);
        // The servos' own end stops.
        self.pan_deg = self.pan_deg.clamp(PAN_MIN_DEG, PAN_MAX_DEG);
        self.tilt_deg = self.tilt_deg.clamp(TILT_MIN_DEG, TILT_MAX_DEG);
    }
}

/// The turret's state as of its newest report.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TurretState {
    /// Measured pan, radians, counter-clockwise from forward (−170° … +170°).
    pub pan_rad: f64,
    /// Measured tilt, radians, up positive (−70° … 90°).
    pub tilt_rad: f64,
    /// Where the pan is going: the last commanded pan after the limits (until the first
    /// command since connecting: the measured pan).
    pub target_pan_rad: f64,
    /// Where the tilt is going (clamped), likewise.
    pub target_tilt_rad: f64,
    /// When the state was measured, seconds (host monotonic time since the driver was
    /// opened for `serial`, the run's clock for `sim`).
    pub stamp_s: f64,
    /// True when both axes are within the settle tolerance of their targets.
    pub settled: bool,
}

impl TurretState {
    /// A state from firmware degrees; `settled` uses `tolerance_deg`.
    pub fn from_firmware(
        pan_deg: f64,
        tilt_deg: f64,
        target: (f64, f64),
        stamp_s: f64,
        tolerance_deg: f64,
    ) -> Self {
        Self {
            pan_rad: pan_rad_from_firmware(pan_deg),
            tilt_rad: tilt_rad_from_firmware(tilt_deg),
            target_pan_rad: pan_rad_from_firmware(target.0),
            target_tilt_rad: tilt_rad_from_firmware(target.1),
            stamp_s,
            settled: (pan_deg - target.0).abs() <= tolerance_deg
                && (tilt_deg - target.1).abs() <= tolerance_deg,
        }
    }
}

/// A pan-tilt camera turret.
///
/// Object-safe and `Send`, so the tracker can hold a `Box<dyn Turret>` and move it to a
/// worker thread. Commands return at once; the motion is the firmware's business, and
/// [`Turret::state`] tells how far it got.
pub trait Turret: Send {
    /// The backend's name, for logs (`"serial"`, `"sim"`).
    fn name(&self) -> &str;

    /// Sets new targets (radians, waymark's convention). The pan goes through the
    /// limits (a target behind the wearer goes the long way round or to the nearer
    /// limit), the tilt is clamped. Non-finite angles are [`TurretError::InvalidCommand`].
    fn command(&mut self, pan_rad: f64, tilt_rad: f64) -> Result<(), TurretError>;

    /// Swings the pan to `pan_rad` at once (full servo speed, no smooth approach), for
    /// handing over to another marker; the tilt target is kept.
    fn jump_pan(&mut self, pan_rad: f64) -> Result<(), TurretError>;

    /// Sends the turret home (pan straight ahead, tilt level).
    fn reset(&mut self) -> Result<(), TurretError>;

    /// The newest state. Real turrets wait at most their report deadline for a report
    /// and fail with [`TurretError::Timeout`] when the device has been silent that long.
    fn state(&mut self) -> Result<TurretState, TurretError>;

    /// Reopens the device after [`TurretError::Disconnected`]. Backends without a device
    /// do nothing.
    fn reconnect(&mut self) -> Result<(), TurretError> {
        Ok(())
    }
}

/// Why a turret failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TurretError {
    /// The configuration cannot work (zero baud rate, a gain above 1, a sim backend
    /// without the simulated clock …). Retrying does not help: fix the configuration.
    #[error("invalid turret configuration: {reason}")]
    InvalidConfig {
        /// What is wrong.
        reason: String,
    },
    /// A command with an angle that is not a finite number. Nothing was sent; retrying
    /// the same command does not help.
    #[error("invalid turret command: {reason}")]
    InvalidCommand {
        /// What is wrong.
        reason: String,
    },
    /// The serial port could not be opened (missing, busy, no permission). Retrying
    /// helps once the device is plugged in (or released by another program).
    #[error("cannot open the turret's serial port {port}")]
    Open {
        /// The port's path.
        port: String,
        /// What the operating system said.
        #[source]
        source: serialport::Error,
    },
    /// No state report for `waited_ms` (a silent device: powered off, crashed, wrong
    /// port). Retrying may help; if it keeps happening, [`Turret::reconnect`].
    #[error("the turret sent no state report for {waited_ms} ms")]
    Timeout {
        /// How long no report came, milliseconds.
        waited_ms: u64,
    },
    /// Bytes keep coming but none is a state report (wrong baud rate, wrong device).
    /// Single garbled reports are skipped and counted, not reported. Retrying may help
    /// after line noise; persistent errors mean the device is not the turret firmware.
    #[error("the turret sends no valid state report, only lines like {line:?}")]
    Protocol {
        /// The newest garbled line (lossily decoded, at most 64 characters).
        line: String,
    },
    /// The serial port vanished (unplugged, the device reset, the pseudo-terminal's
    /// other side closed). Retrying does not help; [`Turret::reconnect`] once the device
    /// is back.
    #[error("the turret's serial port disconnected: {port}")]
    Disconnected {
        /// The port's path.
        port: String,
        /// The I/O error that showed it.
        #[source]
        source: std::io::Error,
    },
    /// Any other I/O error on the port. Retrying may help.
    #[error("I/O error on the turret's serial port {port}")]
    Io {
        /// The port's path.
        port: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
}

impl TurretError {
    /// True for errors after which the next call may well succeed without a reconnect
    /// (a timeout, garbage on the line, a passing I/O error).
    pub fn is_transient(&self) -> bool {
        matches!(
            self,
            Self::Timeout { .. } | Self::Protocol { .. } | Self::Io { .. }
        )
    }
}

/// Picks and configures a turret backend: `[turret] backend = "serial"`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "backend", rename_all = "snake_case", deny_unknown_fields)]
pub enum TurretConfig {
    /// The paper's turret firmware over a serial port (or its emulator on a
    /// pseudo-terminal, `emulator = true`).
    Serial(SerialTurretConfig),
    /// The simulated turret (always available).
    Sim(SimTurretConfig),
}

impl Default for TurretConfig {
    fn default() -> Self {
        Self::Sim(SimTurretConfig::default())
    }
}

impl TurretConfig {
    /// The backend's name in the config.
    pub fn backend(&self) -> &'static str {
        match self {
            Self::Serial(_) => "serial",
            Self::Sim(_) => "sim",
        }
    }

    /// Opens the configured backend. The sim backend runs on the simulated world's clock
    /// (`ctx.sim`); the serial backend ignores the context and opens the port.
    pub fn open(&self, ctx: &OpenContext<'_>) -> Result<Box<dyn Turret>, TurretError> {
        match self {
            Self::Serial(config) if config.emulator => {
                Ok(Box::new(firmware::EmulatedTurret::start(config)?))
            }
            Self::Serial(config) => Ok(Box::new(SerialTurret::open(config.clone())?)),
            Self::Sim(config) => {
                let sim = ctx
                    .require_sim("turret", "sim")
                    .map_err(|reason| TurretError::InvalidConfig { reason })?;
                Ok(Box::new(SimTurret::new(sim.clone(), config.clone())?))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pan_convention_puts_ahead_at_180() {
        assert_eq!(firmware_pan_deg(0.0), 180.0);
        assert!((firmware_pan_deg(90f64.to_radians()) - 270.0).abs() < 1e-9);
        assert!((firmware_pan_deg(-170f64.to_radians()) - 10.0).abs() < 1e-9);
        assert!((pan_rad_from_firmware(350.0) - 170f64.to_radians()).abs() < 1e-12);
        assert!((pan_rad_from_firmware(180.0)).abs() < 1e-12);
        for d in [-170.0, -33.3, 0.0, 12.5, 170.0f64] {
            let back = pan_rad_from_firmware(firmware_pan_deg(d.to_radians()));
            assert!((back - d.to_radians()).abs() < 1e-12);
        }
        assert_eq!(firmware_tilt_deg(0.0), 0.0);
        assert!((tilt_rad_from_firmware(-70.0) - (-70f64).to_radians()).abs() < 1e-12);
    }

    #[test]
    fn raw_units_at_the_ends_and_midpoints() {
        assert_eq!(pan_raw_from_deg(10.0), 100.0);
        assert_eq!(pan_raw_from_deg(350.0), 3980.0);
        assert_eq!(pan_raw_from_deg(180.0), 2040.0);
        assert_eq!(pan_deg_from_raw(2040.0), 180.0);
        assert_eq!(pan_deg_from_raw(100.0), 10.0);
        assert_eq!(pan_deg_from_raw(3980.0), 350.0);
        assert_eq!(tilt_raw_from_deg(-70.0), 1248.0);
        assert_eq!(tilt_raw_from_deg(90.0), 3072.0);
        assert_eq!(tilt_raw_from_deg(10.0), 2160.0);
        assert_eq!(tilt_deg_from_raw(2160.0), 10.0);
        assert_eq!(tilt_deg_from_raw(1248.0), -70.0);
        assert_eq!(tilt_deg_from_raw(3072.0), 90.0);
        // 11.4 raw units per degree on both servos (a 4096-step servo).
        assert!((pan_raw_from_deg(181.0) - 2040.0 - 3880.0 / 340.0).abs() < 1e-9);
    }

    #[test]
    fn limits_wrap_pan_and_clamp_tilt() {
        // The paper's example: input 370° becomes 10°.
        assert_eq!(limit_pan_deg(370.0), Some(10.0));
        assert_eq!(limit_pan_deg(180.0), Some(180.0));
        assert_eq!(limit_pan_deg(10.0), Some(10.0));
        assert_eq!(limit_pan_deg(350.0), Some(350.0));
        assert_eq!(limit_pan_deg(-10.0), Some(350.0));
        assert_eq!(limit_pan_deg(720.0 + 90.0), Some(90.0));
        // In the gap: the nearer limit.
        assert_eq!(limit_pan_deg(355.0), Some(350.0));
        assert_eq!(limit_pan_deg(5.0), Some(10.0));
        assert_eq!(limit_pan_deg(365.0), Some(10.0));
        // Exactly behind (a tie): the low limit.
        assert_eq!(limit_pan_deg(0.0), Some(10.0));
        assert_eq!(limit_pan_deg(f64::NAN), None);
        assert_eq!(limit_tilt_deg(120.0), Some(90.0));
        assert_eq!(limit_tilt_deg(-90.0), Some(-70.0));
        assert_eq!(limit_tilt_deg(12.0), Some(12.0));
        assert_eq!(limit_tilt_deg(f64::INFINITY), None);
    }

    #[test]
    fn the_long_way_round_passes_ahead() {
        let mut m = FirmwareModel::new(Dynamics::default());
        m.command(350.0, 0.0);
        for _ in 0..100 {
            m.tick();
        }
        assert!((m.pan_deg - 350.0).abs() < 1e-6);
        m.command(370.0, 0.0);
        assert_eq!(m.target_pan_deg, 10.0);
        let mut trace = vec![m.pan_deg];
        for _ in 0..100 {
            m.tick();
            trace.push(m.pan_deg);
        }
        assert!(trace.windows(2).all(|w| w[1] <= w[0]), "not monotone");
        assert!(trace.iter().any(|p| (p - 180.0).abs() <= 3.0));
        let ticks = trace
            .iter()
            .position(|p| (p - 10.0).abs() <= 1.0)
            .unwrap_or(999);
        // 340° at 6° a tick, then the P tail: about 1.2 s at 50 Hz.
        assert!((55..=65).contains(&ticks), "{ticks} ticks");
    }

    #[test]
    fn a_90_degree_step_settles_in_a_third_of_a_second() {
        let mut m = FirmwareModel::new(Dynamics::default());
        m.command(270.0, 0.0);
        let mut ticks = 0;
        while (m.pan_deg - 270.0).abs() > 1.0 {
            m.tick();
            ticks += 1;
        }
        assert!((15..=18).contains(&ticks), "{ticks} ticks");
        // A small step is pure P: the error shrinks by 0.3 per tick, no overshoot.
        let mut m = FirmwareModel::new(Dynamics::default());
        m.command(185.0, 0.0);
        m.tick();
        assert!((m.pan_deg - 183.5).abs() < 1e-9);
        for _ in 0..20 {
            m.tick();
            assert!(m.pan_deg <= 185.0);
        }
    }

    #[test]
    fn jump_goes_at_full_speed_and_keeps_tilt() {
        let mut m = FirmwareModel::new(Dynamics::default());
        m.command(180.0, 30.0);
        m.jump_pan(90.0);
        assert_eq!(m.target_tilt_deg, 30.0);
        m.tick();
        assert!((m.pan_deg - 174.0).abs() < 1e-9);
        for _ in 0..15 {
            m.tick();
        }
        assert_eq!(m.pan_deg, 90.0);
        assert!(!m.jumping);
        m.reset();
        assert_eq!((m.target_pan_deg, m.target_tilt_deg), (180.0, 0.0));
        assert!(!m.command(f64::NAN, 0.0));
        assert_eq!(m.target_pan_deg, 180.0);
    }

    #[test]
    fn dynamics_are_validated() {
        assert!(Dynamics::default().validate().is_ok());
        let bad = Dynamics {
            kp: 1.5,
            ..Dynamics::default()
        };
        assert!(matches!(
            bad.validate(),
            Err(TurretError::InvalidConfig { .. })
        ));
    }

    #[test]
    fn config_reads_from_toml_like_json() {
        let c: TurretConfig =
            serde_json::from_str(r#"{"backend":"serial","port":"/dev/ttyUSB1"}"#).unwrap();
        let TurretConfig::Serial(s) = c else {
            panic!("not serial")
        };
        assert_eq!(s.port, "/dev/ttyUSB1");
        assert_eq!(s.baud, SerialTurretConfig::default().baud);
        let c: TurretConfig =
            serde_json::from_str(r#"{"backend":"sim","dynamics":{"kp":0.5}}"#).unwrap();
        let TurretConfig::Sim(s) = c else {
            panic!("not sim")
        };
        assert_eq!(s.dynamics.kp, 0.5);
        assert_eq!(s.dynamics.control_rate_hz, 50.0);
    }

    #[test]
    fn sim_needs_the_world_and_a_missing_port_is_an_open_error() {
        let err = TurretConfig::default()
            .open(&OpenContext::default())
            .err()
            .expect("opened");
        assert!(matches!(err, TurretError::InvalidConfig { .. }), "{err:?}");
        let c = TurretConfig::Serial(SerialTurretConfig {
            port: "/dev/waymark-no-such-port".to_owned(),
            ..SerialTurretConfig::default()
        });
        let err = c.open(&OpenContext::default()).err().expect("opened");
        assert!(matches!(err, TurretError::Open { .. }), "{err:?}");
        assert!(err.to_string().ends_with("/dev/waymark-no-such-port"));
    }
}
