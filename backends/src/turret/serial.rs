//! The turret firmware over a serial port (the paper's Arduino controller, USB serial at
//! 115200 baud), speaking **waymark's turret protocol**.
//!
//! # The protocol
//!
//! ASCII. Every message ends with `;`; the firmware ignores spaces, `\r` and `\n`
//! between messages (the driver sends a `\n` after each `;` for people reading a log).
//! Angles are **firmware degrees** (pan 180° = straight ahead, see the
//! [module docs](super)) written as decimals; the driver sends one decimal (0.1°, the
//! servos resolve 0.09°).
//!
//! | direction | message | meaning |
//! |---|---|---|
//! | host → turret | `<pan>,<tilt>;` e.g. `215.0,-12.5;` | new targets (the paper's command); the firmware applies the limits, approaches with the P-controller |
//! | host → turret | `J<pan>;` e.g. `J90.0;` | jump: the pan swings straight to `<pan>` at full servo speed (marker hand-over); the tilt target is kept |
//! | host → turret | `R;` | reset: both targets back home (180°, 0°), approached by the controller |
//! | turret → host | `<pan_state>,<tilt_state>;` e.g. `179.9,0.0;` | the servos' current positions, sent every control tick (50 Hz) |
//!
//! The paper defines the command and the report; it only says reset and jump exist, so
//! `R;` and `J<pan>;` are waymark's. The driver applies the limits itself before sending
//! (so it knows where the turret is going: [`TurretState::target_pan_rad`]); the
//! firmware applies them again, which changes nothing.
//!
//! # Reading reports
//!
//! [`Turret::state`] first reads whatever has arrived, without blocking, and keeps the
//! newest valid report. If that report is younger than `report_timeout_ms` it is
//! returned at once. Otherwise the driver waits for one until `report_timeout_ms` after
//! the newest report (or after connecting, or after the previous failure); then it fails
//! with [`TurretError::Timeout`] (`waited_ms`: since the newest report) — or with
//! [`TurretError::Protocol`] if bytes did arrive in that time but none made a valid
//! report (wrong baud rate, wrong device). So a silent device fails the first call at
//! most `report_timeout_ms` after its last report, and each later call waits that long
//! again, picking the device up as soon as it talks.
//!
//! A report is valid when it is `<number>,<number>;` with both numbers within a degree
//! of the firmware's ranges. Anything else between two separators — garbage bytes, a
//! line cut short by `\r`/`\n`, more than [`MAX_MESSAGE_LEN`] bytes without a `;` — is
//! skipped and counted ([`SerialTurret::garbage_count`]); a report split across reads is
//! put back together. A report that lost its beginning to a glitch and still parses
//! (`…70.0,0.0;` of `170.0,0.0;`) cannot be told apart; the next report, 20 ms later,
//! corrects it.
//!
//! # Unplugging
//!
//! An I/O error that means the port is gone (hang-up, `EIO`, `ENXIO`, `ENODEV`) gives
//! [`TurretError::Disconnected`]; every call fails the same way until
//! [`Turret::reconnect`] reopens the same path (or [`SerialTurret::reconnect_to`]
//! another one — a USB adapter that came back under a new name, or in the tests a new
//! pseudo-terminal). After reconnecting the driver forgets its targets and reports.

use crate::serial_port::is_disconnect;
use std::io::{self, Read, Write};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use serialport::{ClearBuffer, SerialPort};

use super::{
    HOME_PAN_DEG, HOME_TILT_DEG, PAN_MAX_DEG, PAN_MIN_DEG, TILT_MAX_DEG, TILT_MIN_DEG, Turret,
    TurretError, TurretState, firmware_pan_deg, firmware_tilt_deg, limit_pan_deg, limit_tilt_deg,
};

/// The longest message the parser waits for a `;` before dropping the bytes as garbage.
pub const MAX_MESSAGE_LEN: usize = 64;

/// How far outside the firmware's ranges a reported angle may lie (degrees) and still be
/// accepted (and clamped into them).
const REPORT_SLACK_DEG: f64 = 1.0;

/// Settings of the serial turret driver.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SerialTurretConfig {
    /// The serial port's path (default `/dev/ttyUSB0`, the Arduino's USB adapter).
    pub port: String,
    /// Baud rate (default 115200).
    pub baud: u32,
    /// A state older than this is stale; a device silent this long is
    /// [`TurretError::Timeout`], milliseconds (default 500, 25 missed reports).
    pub report_timeout_ms: u64,
    /// An axis within this many degrees of its target counts as settled (default 1°).
    pub settle_tolerance_deg: f64,
    /// Start the turret firmware's emulator on a pseudo-terminal and talk to it instead
    /// of `port` (default false): the rig's hardware-in-the-loop simulation
    /// (`packaging/rig-sim.toml`). The emulator runs on the wall clock, so a run with it
    /// is paced to real time.
    pub emulator: bool,
}

impl Default for SerialTurretConfig {
    fn default() -> Self {
        Self {
            port: "/dev/ttyUSB0".to_owned(),
            baud: 115_200,
            report_timeout_ms: 500,
            settle_tolerance_deg: 1.0,
            emulator: false,
        }
    }
}

/// One message of the protocol, host to turret.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TurretCommand {
    /// `<pan>,<tilt>;`: new targets, firmware degrees.
    Target {
        /// Pan target, firmware degrees.
        pan_deg: f64,
        /// Tilt target, degrees.
        tilt_deg: f64,
    },
    /// `J<pan>;`: jump the pan.
    Jump {
        /// Pan target, firmware degrees.
        pan_deg: f64,
    },
    /// `R;`: reset.
    Reset,
}

impl TurretCommand {
    /// The message as sent (with the trailing `\n`).
    pub fn to_wire(&self) -> String {
        match self {
            Self::Target { pan_deg, tilt_deg } => format!("{pan_deg:.1},{tilt_deg:.1};\n"),
            Self::Jump { pan_deg } => format!("J{pan_deg:.1};\n"),
            Self::Reset => "R;\n".to_owned(),
        }
    }

    /// Parses one message without its `;` (the firmware's side; surrounding whitespace
    /// allowed). `None` for anything else, including non-finite numbers.
    pub fn parse(message: &[u8]) -> Option<Self> {
        let text = std::str::from_utf8(message).ok()?.trim();
        if text == "R" {
            return Some(Self::Reset);
        }
        if let Some(pan) = text.strip_prefix('J') {
            return Some(Self::Jump {
                pan_deg: number(pan)?,
            });
        }
        let (pan_deg, tilt_deg) = pair(text)?;
        Some(Self::Target { pan_deg, tilt_deg })
    }
}

fn number(text: &str) -> Option<f64> {
    text.trim().parse::<f64>().ok().filter(|v| v.is_finite())
}

fn pair(text: &str) -> Option<(f64, f64)> {
    let (a, b) = text.split_once(',')?;
    Some((number(a)?, number(b)?))
}

/// A state report as the firmware sends it: `<pan_state>,<tilt_state>;\r\n`.
pub fn format_report(pan_deg: f64, tilt_deg: f64) -> String {
    format!("{pan_deg:.1},{tilt_deg:.1};\r\n")
}

/// Parses one report without its `;`: two finite numbers, pan within 1° of 10° … 350°
/// and tilt within 1° of −70° … 90° (then clamped into the ranges). `None` otherwise.
pub fn parse_report(message: &[u8]) -> Option<(f64, f64)> {
    let text = std::str::from_utf8(message).ok()?.trim();
    let (pan, tilt) = pair(text)?;
    let ok =
        |v: f64, lo: f64, hi: f64| (lo - REPORT_SLACK_DEG..=hi + REPORT_SLACK_DEG).contains(&v);
    (ok(pan, PAN_MIN_DEG, PAN_MAX_DEG) && ok(tilt, TILT_MIN_DEG, TILT_MAX_DEG)).then(|| {
        (
            pan.clamp(PAN_MIN_DEG, PAN_MAX_DEG),
            tilt.clamp(TILT_MIN_DEG, TILT_MAX_DEG),
        )
    })
}

/// A piece of the byte stream between separators.
#[derive(Clone, Debug, PartialEq)]
pub enum Frame {
    /// Bytes ended by `;` (without it).
    Message(Vec<u8>),
    /// Bytes ended by `\r` or `\n` without a `;`, or [`MAX_MESSAGE_LEN`] bytes without
    /// any separator: a cut-off or garbled message.
    Broken(Vec<u8>),
}

/// Takes every complete frame off the front of `buf` (both sides of the protocol use
/// it); an incomplete tail stays in `buf` for the next read. Empty frames (`\r\n` after
/// a `;`) are dropped.
pub fn take_frames(buf: &mut Vec<u8>) -> Vec<Frame> {
    let mut frames = Vec::new();
    let mut start = 0;
    for (i, &b) in buf.iter().enumerate() {
        let body = || buf[start..i].to_vec();
        match b {
            b';' => {
                frames.push(Frame::Message(body()));
                start = i + 1;
            }
            b'\r' | b'\n' => {
                if i > start {
                    frames.push(Frame::Broken(body()));
                }
                start = i + 1;
            }
            _ => {}
        }
    }
    buf.drain(..start);
    if buf.len() > MAX_MESSAGE_LEN {
        frames.push(Frame::Broken(std::mem::take(buf)));
    }
    frames
}

/// A valid report and when it arrived.
#[derive(Clone, Copy, Debug)]
struct Report {
    pan_deg: f64,
    tilt_deg: f64,
    at: Instant,
}

/// The turret firmware on a serial port (see the module docs).
pub struct SerialTurret {
    config: SerialTurretConfig,
    port: Option<Box<dyn SerialPort>>,
    buf: Vec<u8>,
    epoch: Instant,
    connected_at: Instant,
    newest: Option<Report>,
    target: Option<(f64, f64)>,
    garbage: u64,
    last_garbage: Option<(Instant, String)>,
    failed_at: Option<Instant>,
}

impl std::fmt::Debug for SerialTurret {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SerialTurret")
            .field("config", &self.config)
            .field("connected", &self.port.is_some())
            .field("newest", &self.newest)
            .field("target", &self.target)
            .field("garbage", &self.garbage)
            .finish_non_exhaustive()
    }
}

impl SerialTurret {
    /// Opens `config.port`. No handshake: the first [`Turret::state`] waits for the
    /// first report.
    pub fn open(config: SerialTurretConfig) -> Result<Self, TurretError> {
        if config.baud == 0 || config.report_timeout_ms == 0 {
            return Err(TurretError::InvalidConfig {
                reason: format!(
                    "baud and report_timeout_ms must be > 0 (got {} and {})",
                    config.baud, config.report_timeout_ms
                ),
            });
        }
        if !(config.settle_tolerance_deg.is_finite() && config.settle_tolerance_deg >= 0.0) {
            return Err(TurretError::InvalidConfig {
                reason: "settle_tolerance_deg must be zero or more".to_owned(),
            });
        }
        let now = Instant::now();
        let mut turret = Self {
            config,
            port: None,
            buf: Vec::new(),
            epoch: now,
            connected_at: now,
            newest: None,
            target: None,
            garbage: 0,
            last_garbage: None,
            failed_at: None,
        };
        turret.connect()?;
        Ok(turret)
    }

    /// The settings in use.
    pub fn config(&self) -> &SerialTurretConfig {
        &self.config
    }

    /// How many garbled messages were skipped since opening.
    pub fn garbage_count(&self) -> u64 {
        self.garbage
    }

    /// True while the port is open (false after [`TurretError::Disconnected`]).
    pub fn is_connected(&self) -> bool {
        self.port.is_some()
    }

    /// Switches to another port path and reconnects there. On failure the new path is
    /// kept for the next [`Turret::reconnect`].
    pub fn reconnect_to(&mut self, port: impl Into<String>) -> Result<(), TurretError> {
        self.config.port = port.into();
        self.reconnect()
    }

    fn connect(&mut self) -> Result<(), TurretError> {
        self.port = None;
        self.buf.clear();
        self.newest = None;
        self.target = None;
        self.last_garbage = None;
        self.failed_at = None;
        let port = serialport::new(&self.config.port, self.config.baud)
            .timeout(Duration::from_millis(20))
            .open()
            .map_err(|source| TurretError::Open {
                port: self.config.port.clone(),
                source,
            })?;
        if let Err(e) = port.clear(ClearBuffer::Input) {
            tracing::debug!(error = %e, port = %self.config.port, "could not flush the input");
        }
        self.port = Some(port);
        self.connected_at = Instant::now();
        tracing::info!(port = %self.config.port, "turret connected");
        Ok(())
    }

    fn port_mut(&mut self) -> Result<&mut Box<dyn SerialPort>, TurretError> {
        let name = self.config.port.clone();
        self.port.as_mut().ok_or_else(|| TurretError::Disconnected {
            port: name,
            source: io::Error::new(
                io::ErrorKind::NotConnected,
                "the port is closed; reconnect first",
            ),
        })
    }

    /// Classifies an I/O error; a vanished port closes it.
    fn io_error(&mut self, source: io::Error) -> TurretError {
        let port = self.config.port.clone();
        if is_disconnect(&source) {
            tracing::debug!(error = %source, port = %port, "turret port vanished");
            self.port = None;
            TurretError::Disconnected { port, source }
        } else {
            TurretError::Io { port, source }
        }
    }

    fn send(&mut self, command: TurretCommand) -> Result<(), TurretError> {
        let wire = command.to_wire();
        let port = self.port_mut()?;
        // No `flush`: a tty write reaches the kernel at once, and serialport's flush
        // (`tcdrain`) hides the errno that tells a vanished port from other errors.
        let written = port.write_all(wire.as_bytes());
        written.map_err(|e| self.io_error(e))
    }

    /// One read of at most `wait`; `Ok(false)` when nothing came in time.
    fn read_once(&mut self, wait: Duration) -> Result<bool, TurretError> {
        let mut chunk = [0u8; 1024];
        let port = self.port_mut()?;
        let got = port
            .set_timeout(wait)
            .map_err(io::Error::from)
            .and_then(|()| port.read(&mut chunk));
        match got {
            Ok(0) => Err(self.io_error(io::Error::new(
                io::ErrorKind::UnexpectedEof,
                "end of file on the serial port",
            ))),
            Ok(n) => {
                self.buf.extend_from_slice(&chunk[..n]);
                self.parse();
                Ok(true)
            }
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::TimedOut
                        | io::ErrorKind::WouldBlock
                        | io::ErrorKind::Interrupted
                ) =>
            {
                Ok(false)
            }
            Err(e) => Err(self.io_error(e)),
        }
    }

    /// Reads everything that has arrived, without waiting.
    fn drain(&mut self) -> Result<(), TurretError> {
        for _ in 0..64 {
            if !self.read_once(Duration::ZERO)? {
                break;
            }
        }
        Ok(())
    }

    fn parse(&mut self) {
        let now = Instant::now();
        for frame in take_frames(&mut self.buf) {
            let bad = match frame {
                Frame::Message(m) => match parse_report(&m) {
                    Some((pan_deg, tilt_deg)) => {
                        self.newest = Some(Report {
                            pan_deg,
                            tilt_deg,
                            at: now,
                        });
                        continue;
                    }
                    None if m.iter().all(u8::is_ascii_whitespace) => continue,
                    None => m,
                },
                Frame::Broken(b) => b,
            };
            self.garbage += 1;
            let mut line = String::from_utf8_lossy(&bad).into_owned();
            if let Some((cut, _)) = line.char_indices().nth(64) {
                line.truncate(cut);
            }
            tracing::trace!(line = %line, "skipped a garbled turret message");
            self.last_garbage = Some((now, line));
        }
    }

    fn make_state(&self, r: Report) -> TurretState {
        TurretState::from_firmware(
            r.pan_deg,
            r.tilt_deg,
            self.target.unwrap_or((r.pan_deg, r.tilt_deg)),
            r.at.duration_since(self.epoch).as_secs_f64(),
            self.config.settle_tolerance_deg,
        )
    }
}

fn finite(what: &str, v: f64) -> Result<(), TurretError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(TurretError::InvalidCommand {
            reason: format!("{what} is {v}"),
        })
    }
}

impl Turret for SerialTurret {
    fn name(&self) -> &str {
        "serial"
    }

    fn command(&mut self, pan_rad: f64, tilt_rad: f64) -> Result<(), TurretError> {
        finite("pan", pan_rad)?;
        finite("tilt", tilt_rad)?;
        let (Some(pan_deg), Some(tilt_deg)) = (
            limit_pan_deg(firmware_pan_deg(pan_rad)),
            limit_tilt_deg(firmware_tilt_deg(tilt_rad)),
        ) else {
            return Err(TurretError::InvalidCommand {
                reason: format!("pan {pan_rad} rad, tilt {tilt_rad} rad"),
            });
        };
        self.send(TurretCommand::Target { pan_deg, tilt_deg })?;
        self.target = Some((pan_deg, tilt_deg));
        Ok(())
    }

    fn jump_pan(&mut self, pan_rad: f64) -> Result<(), TurretError> {
        finite("pan", pan_rad)?;
        let Some(pan_deg) = limit_pan_deg(firmware_pan_deg(pan_rad)) else {
            return Err(TurretError::InvalidCommand {
                reason: format!("pan {pan_rad} rad"),
            });
        };
        self.send(TurretCommand::Jump { pan_deg })?;
        let tilt_deg = self
            .target
            .map(|t| t.1)
            .or(self.newest.map(|r| r.tilt_deg))
            .unwrap_or(HOME_TILT_DEG);
        self.target = Some((pan_deg, tilt_deg));
        Ok(())
    }

    fn reset(&mut self) -> Result<(), TurretError> {
        self.send(TurretCommand::Reset)?;
        self.target = Some((HOME_PAN_DEG, HOME_TILT_DEG));
        Ok(())
    }

    fn state(&mut self) -> Result<TurretState, TurretError> {
        self.drain()?;
        let timeout = Duration::from_millis(self.config.report_timeout_ms);
        loop {
            let now = Instant::now();
            if let Some(r) = self.newest
                && now.duration_since(r.at) <= timeout
            {
                return Ok(self.make_state(r));
            }
            // Wait from the newest report (or connecting), or from the last failure:
            // after a timeout each call waits again, so a device that comes back is
            // picked up.
            let last_heard = self.newest.map_or(self.connected_at, |r| r.at);
            let since = self.failed_at.map_or(last_heard, |f| f.max(last_heard));
            if now >= since + timeout {
                self.failed_at = Some(now);
                if let Some((at, line)) = &self.last_garbage
                    && *at >= last_heard
                    && now.duration_since(*at) <= timeout
                {
                    return Err(TurretError::Protocol { line: line.clone() });
                }
                return Err(TurretError::Timeout {
                    waited_ms: now.duration_since(last_heard).as_millis() as u64,
                });
            }
            let deadline = since + timeout;
            let wait = (deadline - now)
                .min(Duration::from_millis(20))
                .max(Duration::from_millis(1));
            self.read_once(wait)?;
        }
    }

    fn reconnect(&mut self) -> Result<(), TurretError> {
        tracing::info!(port = %self.config.port, "reconnecting the turret");
        self.connect()
    }
}

#[cfg(test)]
mod tests;
