//! The `serial` base: a differential-drive controller on a serial port, speaking a
//! line protocol (ASCII, one message per line, `\n` ends a line, `\r` is ignored):
//!
//! | direction | message | meaning |
//! |---|---|---|
//! | host → base | `V <v> <w>` | drive at `v` mm/s forward and `w` mrad/s counter-clockwise (integers) |
//! | host → base | `S` | stop now |
//! | base → host | `O <t> <x> <y> <th>` | odometry at controller time `t` ms: `x`, `y` in mm, heading `th` in mrad, from the power-on pose; at least 10 Hz |
//! | base → host | `E <text>` | an error the controller reports (logged) |
//!
//! The controller stops by itself when no `V` came for 500 ms (its watchdog), so a host
//! that hangs or loses the port never leaves the robot driving. The driver sends every
//! command at once, skips lines it cannot parse (counted), and reports
//! [`BaseError::Timeout`] when no odometry came for `report_timeout_ms`.
//!
//! [`Emulator`] runs such a controller on a pseudo-terminal (a unicycle on the wall
//! clock, the watchdog included) for the tests, as the turret's firmware emulator does.

use std::io::{self, Read, Write};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use serialport::{SerialPort, TTYPort};
use waymark_maps::pose::pose2;

use super::{Base, BaseError, Odometry, check_command};

/// How long the controller keeps a command without a new one, milliseconds.
pub const WATCHDOG_MS: u64 = 500;

/// Settings of the serial base: `[base] backend = "serial"`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SerialBaseConfig {
    /// The serial port (default `/dev/ttyACM0`).
    pub port: String,
    /// Baud rate (default 115200).
    pub baud: u32,
    /// No odometry for this long is [`BaseError::Timeout`], milliseconds (default 500).
    pub report_timeout_ms: u64,
    /// Top speed sent, m/s (default 0.8).
    pub max_speed_m_s: f64,
    /// Top turn rate sent, rad/s (default 2).
    pub max_turn_rate_rad_s: f64,
}

impl Default for SerialBaseConfig {
    fn default() -> Self {
        Self {
            port: "/dev/ttyACM0".to_owned(),
            baud: 115_200,
            report_timeout_ms: 500,
            max_speed_m_s: 0.8,
            max_turn_rate_rad_s: 2.0,
        }
    }
}

/// Parses an odometry line `O <t_ms> <x_mm> <y_mm> <th_mrad>`: (seconds, metres,
/// metres, radians).
pub fn parse_odometry(line: &str) -> Option<(f64, f64, f64, f64)> {
    let mut it = line.trim().split_ascii_whitespace();
    if it.next()? != "O" {
        return None;
    }
    let mut num = || it.next()?.parse::<i64>().ok();
    let (t, x, y, th) = (num()?, num()?, num()?, num()?);
    Some((
        t as f64 / 1e3,
        x as f64 / 1e3,
        y as f64 / 1e3,
        th as f64 / 1e3,
    ))
}

/// The command line for `v` m/s and `w` rad/s.
pub fn format_command(v_m_s: f64, omega_rad_s: f64) -> String {
    format!(
        "V {} {}\n",
        (v_m_s * 1e3).round() as i64,
        (omega_rad_s * 1e3).round() as i64
    )
}

/// The base controller on a serial port (see the module docs).
pub struct SerialBase {
    config: SerialBaseConfig,
    port: Box<dyn SerialPort>,
    buf: Vec<u8>,
    epoch: Instant,
    newest: Option<(Odometry, Instant)>,
    garbage: u64,
}

impl SerialBase {
    /// Opens the port (no handshake: the first odometry call waits for a report).
    pub fn open(config: SerialBaseConfig) -> Result<Self, BaseError> {
        if config.baud == 0 || config.report_timeout_ms == 0 {
            return Err(BaseError::InvalidConfig {
                reason: "baud and report_timeout_ms must be > 0".to_owned(),
            });
        }
        let port = serialport::new(&config.port, config.baud)
            .timeout(Duration::from_millis(10))
            .open()
            .map_err(|source| BaseError::Open {
                port: config.port.clone(),
                source,
            })?;
        Ok(Self {
            config,
            port,
            buf: Vec::new(),
            epoch: Instant::now(),
            newest: None,
            garbage: 0,
        })
    }

    /// Lines skipped as unparseable since opening.
    pub fn garbage_count(&self) -> u64 {
        self.garbage
    }

    fn io_error(&self, source: io::Error) -> BaseError {
        let port = self.config.port.clone();
        if crate::serial_port::is_disconnect(&source) {
            BaseError::Disconnected { port, source }
        } else {
            BaseError::Io { port, source }
        }
    }

    fn send(&mut self, line: &str) -> Result<(), BaseError> {
        self.port
            .write_all(line.as_bytes())
            .map_err(|e| self.io_error(e))
    }

    /// Reads what has arrived (waiting at most `wait`), keeping the newest odometry;
    /// true when bytes came.
    fn read(&mut self, wait: Duration) -> Result<bool, BaseError> {
        let mut chunk = [0u8; 512];
        let got = self
            .port
            .set_timeout(wait)
            .map_err(io::Error::from)
            .and_then(|()| self.port.read(&mut chunk));
        match got {
            Ok(0) => {
                return Err(self.io_error(io::Error::new(
                    io::ErrorKind::UnexpectedEof,
                    "end of file on the serial port",
                )));
            }
            Ok(n) => self.buf.extend_from_slice(&chunk[..n]),
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::TimedOut | io::ErrorKind::WouldBlock
                ) => {}
            Err(e) => return Err(self.io_error(e)),
        }
        while let Some(end) = self.buf.iter().position(|&b| b == b'\n') {
            let line: Vec<u8> = self.buf.drain(..=end).collect();
            let text = String::from_utf8_lossy(&line);
            let text = text.trim();
            if text.is_empty() {
                continue;
            }
            if let Some((_t, x, y, th)) = parse_odometry(text) {
                let now = Instant::now();
                let odometry = Odometry {
                    pose: pose2(x, y, th),
                    stamp_s: (now - self.epoch).as_secs_f64(),
                };
                self.newest = Some((odometry, now));
            } else if let Some(err) = text.strip_prefix("E ") {
                tracing::warn!(port = %self.config.port, "the base reports: {err}");
            } else {
                self.garbage += 1;
                tracing::trace!(line = %text, "skipped a garbled base line");
            }
        }
        if self.buf.len() > 256 {
            // No newline in 256 bytes: not this protocol.
            self.buf.clear();
            self.garbage += 1;
        }
        Ok(true)
    }
}

impl Base for SerialBase {
    fn name(&self) -> &str {
        "serial"
    }

    fn command(&mut self, v_m_s: f64, omega_rad_s: f64) -> Result<(), BaseError> {
        check_command(v_m_s, omega_rad_s)?;
        let c = &self.config;
        let line = format_command(
            v_m_s.clamp(-c.max_speed_m_s, c.max_speed_m_s),
            omega_rad_s.clamp(-c.max_turn_rate_rad_s, c.max_turn_rate_rad_s),
        );
        self.send(&line)
    }

    fn odometry(&mut self, _now_s: f64) -> Result<Odometry, BaseError> {
        let timeout = Duration::from_millis(self.config.report_timeout_ms);
        let started = Instant::now();
        // Everything that has arrived, so that the newest report wins.
        for _ in 0..256 {
            if !self.read(Duration::ZERO)? {
                break;
            }
        }
        loop {
            if let Some((o, at)) = self.newest
                && at.elapsed() < timeout
            {
                return Ok(o);
            }
            let waited = self.newest.map_or(started.elapsed(), |(_, at)| {
                at.elapsed().max(started.elapsed())
            });
            if waited >= timeout || started.elapsed() >= timeout {
                return Err(BaseError::Timeout {
                    waited_ms: waited.as_millis() as u64,
                });
            }
            self.read(Duration::from_millis(10))?;
        }
    }

    fn stop(&mut self) -> Result<(), BaseError> {
        self.send("S\n")
    }
}

/// What the emulated controller saw.
#[derive(Debug, Default)]
pub struct EmulatorTrace {
    /// Every line received.
    pub lines: Vec<String>,
    /// Times the watchdog stopped the base.
    pub watchdog_stops: u32,
}

/// A differential-drive controller emulated on a pseudo-terminal (see the module docs):
/// it drives a unicycle at the commanded speed on the wall clock, reports odometry at
/// 50 Hz and stops when commands stop coming for [`WATCHDOG_MS`].
pub struct Emulator {
    /// The slave's path, for the driver to open.
    pub path: String,
    /// Set to send garbage before every report.
    pub garbage: Arc<AtomicBool>,
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<EmulatorTrace>>,
    _slave: TTYPort,
}

impl Emulator {
    /// Starts the controller on a new pseudo-terminal.
    pub fn start() -> io::Result<Self> {
        let (master, slave) = TTYPort::pair().map_err(io::Error::from)?;
        let path = slave
            .name()
            .ok_or_else(|| io::Error::other("the pseudo-terminal's slave has no name"))?;
        let stop = Arc::new(AtomicBool::new(false));
        let garbage = Arc::new(AtomicBool::new(false));
        let (s, g) = (stop.clone(), garbage.clone());
        let handle = std::thread::Builder::new()
            .name("base-controller-emulator".to_owned())
            .spawn(move || emulate(master, &s, &g))?;
        Ok(Self {
            path,
            garbage,
            stop,
            handle: Some(handle),
            _slave: slave,
        })
    }

    /// Stops the emulator and returns what it saw.
    pub fn finish(mut self) -> EmulatorTrace {
        self.halt()
    }

    fn halt(&mut self) -> EmulatorTrace {
        self.stop.store(true, Ordering::SeqCst);
        self.handle
            .take()
            .and_then(|h| h.join().ok())
            .unwrap_or_default()
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        self.halt();
    }
}

fn emulate(mut master: TTYPort, stop: &AtomicBool, garbage: &AtomicBool) -> EmulatorTrace {
    let mut trace = EmulatorTrace::default();
    let (mut x, mut y, mut th) = (0.0f64, 0.0f64, 0.0f64);
    let (mut v, mut w) = (0.0f64, 0.0f64);
    let t0 = Instant::now();
    let mut last = t0;
    let mut last_command = t0;
    let mut buf = Vec::new();
    let tick = Duration::from_millis(20);
    let mut next = t0 + tick;
    while !stop.load(Ordering::SeqCst) {
        let now = Instant::now();
        if now < next {
            let mut chunk = [0u8; 256];
            let got = master
                .set_timeout((next - now).max(Duration::from_millis(1)))
                .map_err(io::Error::from)
                .and_then(|()| master.read(&mut chunk));
            match got {
                Ok(n) => buf.extend_from_slice(&chunk[..n]),
                Err(e) if e.kind() == io::ErrorKind::TimedOut => {}
                Err(_) => return trace,
            }
            while let Some(end) = buf.iter().position(|&b| b == b'\n') {
                let line: Vec<u8> = buf.drain(..=end).collect();
                let text = String::from_utf8_lossy(&line).trim().to_owned();
                let mut it = text.split_ascii_whitespace();
                match (it.next(), it.next(), it.next()) {
                    (Some("V"), Some(a), Some(b)) => {
                        if let (Ok(a), Ok(b)) = (a.parse::<i64>(), b.parse::<i64>()) {
                            v = a as f64 / 1e3;
                            w = b as f64 / 1e3;
                            last_command = Instant::now();
                        }
                    }
                    (Some("S"), None, None) => (v, w) = (0.0, 0.0),
                    _ => {}
                }
                trace.lines.push(text);
            }
            continue;
        }
        next += tick;
        let dt = (now - last).as_secs_f64();
        last = now;
        if (v != 0.0 || w != 0.0) && now - last_command > Duration::from_millis(WATCHDOG_MS) {
            (v, w) = (0.0, 0.0);
            trace.watchdog_stops += 1;
        }
        let mid = th + 0.5 * w * dt;
        x += v * dt * mid.cos();
        y += v * dt * mid.sin();
        th += w * dt;
        let mut report = String::new();
        if garbage.load(Ordering::SeqCst) {
            report.push_str("\u{1}#junk 12 x\nO 1 2\n");
        }
        report.push_str(&format!(
            "O {} {} {} {}\n",
            (now - t0).as_millis(),
            (x * 1e3).round() as i64,
            (y * 1e3).round() as i64,
            (th * 1e3).round() as i64
        ));
        let _ = master.set_timeout(Duration::from_millis(5));
        match master.write_all(report.as_bytes()) {
            Ok(()) => {}
            Err(e) if e.kind() == io::ErrorKind::TimedOut => {}
            Err(_) => return trace,
        }
    }
    trace
}

#[cfg(test)]
mod tests {
    use super::*;
    use waymark_maps::pose::{heading, position};

    #[test]
    fn lines_parse_and_format() {
        assert_eq!(
            parse_odometry("O 1500 1200 -300 1571"),
            Some((1.5, 1.2, -0.3, 1.571))
        );
        assert_eq!(parse_odometry("O 1 2 3"), None);
        assert_eq!(parse_odometry("X 1 2 3 4"), None);
        assert_eq!(format_command(0.25, -0.5), "V 250 -500\n");
    }

    #[test]
    fn it_drives_the_emulated_controller_skips_garbage_and_the_watchdog_stops_it() {
        let emu = Emulator::start().unwrap();
        let mut base = SerialBase::open(SerialBaseConfig {
            port: emu.path.clone(),
            ..SerialBaseConfig::default()
        })
        .unwrap();
        let o0 = base.odometry(0.0).unwrap();
        emu.garbage.store(true, Ordering::SeqCst);
        let t = Instant::now();
        while t.elapsed() < Duration::from_millis(600) {
            base.command(0.5, 0.5).unwrap();
            std::thread::sleep(Duration::from_millis(50));
        }
        let o1 = base.odometry(0.0).unwrap();
        let moved = (position(&o1.pose) - position(&o0.pose)).norm();
        assert!(
            (0.2..0.4).contains(&moved),
            "moved {moved} m in 0.6 s at 0.5 m/s"
        );
        assert!(heading(&o1.pose) > 0.2, "{}", heading(&o1.pose));
        assert!(base.garbage_count() > 0);
        // Commands stop: the watchdog stops the base within 0.5 s.
        std::thread::sleep(Duration::from_millis(800));
        let a = base.odometry(0.0).unwrap();
        std::thread::sleep(Duration::from_millis(300));
        let b = base.odometry(0.0).unwrap();
        assert!((position(&b.pose) - position(&a.pose)).norm() < 1e-3);
        base.stop().unwrap();
        std::thread::sleep(Duration::from_millis(100));
        let trace = emu.finish();
        assert!(trace.watchdog_stops >= 1);
        assert!(trace.lines.iter().any(|l| l == "S"));
        assert!(trace.lines.iter().any(|l| l == "V 500 500"));
    }

    #[test]
    fn a_silent_controller_is_a_timeout() {
        let (_master, slave) = TTYPort::pair().unwrap();
        let mut base = SerialBase::open(SerialBaseConfig {
            port: slave.name().unwrap(),
            report_timeout_ms: 100,
            ..SerialBaseConfig::default()
        })
        .unwrap();
        assert!(matches!(base.odometry(0.0), Err(BaseError::Timeout { .. })));
    }
}
