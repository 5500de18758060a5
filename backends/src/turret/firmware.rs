//! The turret firmware emulated on a pseudo-terminal, for the tests and the rig's
//! hardware-in-the-loop simulation (`[localizer.turret] backend = "serial"`, `emulator =
//! true`): a named thread on the master side runs the [`FirmwareModel`] (the same limits
//! and P-controller as the sim backend) on the wall clock, parses commands with
//! [`TurretCommand::parse`] and sends a [`format_report`] every control tick (50 Hz). The
//! driver opens the slave by its path, exactly as it would open `/dev/ttyUSB0`.
//!
//! Faults are switched on through [`Faults`] while it runs: garbage bursts, reports cut
//! into pieces or cut short, silence, garbage only, and vanishing (the thread exits and
//! closes the master, so the port disappears). It keeps the master open until told to
//! stop or to vanish (serialport 4.10.1 loses a reply whose writer closes at once).

use std::io::{self, Read, Write};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serialport::{SerialPort, TTYPort};

use super::serial::{
    Frame, SerialTurret, SerialTurretConfig, TurretCommand, format_report, take_frames,
};
use super::{Dynamics, FirmwareModel, Turret, TurretError, TurretState};

/// Faults to inject, switched while the emulator runs.
#[derive(Debug, Default)]
pub struct Faults {
    /// The next `n` reports come with garbage bytes and broken messages before them.
    pub garbage_bursts: AtomicU32,
    /// The next `n` reports are each preceded by a cut-short report and written in two
    /// pieces a few milliseconds apart.
    pub partial: AtomicU32,
    /// No reports at all while set (the controller keeps running).
    pub silent: AtomicBool,
    /// Garbage instead of every report while set.
    pub garbage_only: AtomicBool,
    /// The emulator exits and closes the master: the port vanishes.
    pub vanish: AtomicBool,
    stop: AtomicBool,
}

/// What the emulator saw and did. The pan of the newest [`TRACE_TICKS`] ticks (a minute)
/// and as many of the newest messages are kept, so that an emulator running for hours
/// does not grow.
#[derive(Debug, Default)]
pub struct Trace {
    /// Every message received, as text (without the `;`).
    pub messages: Vec<String>,
    /// The pan after every control tick, firmware degrees.
    pub pan_deg: Vec<f64>,
}

/// A running emulator and the slave side of its pseudo-terminal.
pub struct Emulator {
    /// Switch faults here.
    pub faults: Arc<Faults>,
    /// The slave's path, for the driver to open.
    pub path: String,
    handle: Option<JoinHandle<Trace>>,
    // Held so that the path lives as long as the emulator.
    _slave: TTYPort,
}

impl Emulator {
    /// A new pseudo-terminal with the firmware at home on its master. Fails when the
    /// system has no pseudo-terminal to give or the thread cannot start.
    pub fn start() -> io::Result<Self> {
        let (master, slave) = TTYPort::pair().map_err(io::Error::from)?;
        let path = slave
            .name()
            .ok_or_else(|| io::Error::other("the pseudo-terminal's slave has no name"))?;
        let faults = Arc::new(Faults::default());
        let f = faults.clone();
        let handle = std::thread::Builder::new()
            .name("turret-firmware-emulator".to_owned())
            .spawn(move || run(master, &f))?;
        Ok(Self {
            faults,
            path,
            handle: Some(handle),
            _slave: slave,
        })
    }

    /// True once the emulator's thread has ended (stopped, vanished, or its port
    /// failed).
    pub fn ended(&self) -> bool {
        self.handle.as_ref().is_none_or(JoinHandle::is_finished)
    }

    /// Stops the emulator (if it has not vanished) and returns its trace.
    pub fn finish(mut self) -> Trace {
        self.stop()
    }

    fn stop(&mut self) -> Trace {
        self.faults.stop.store(true, Ordering::SeqCst);
        self.handle
            .take()
            .and_then(|h| h.join().ok())
            .unwrap_or_default()
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        self.stop();
    }
}

/// How many control ticks of pan [`Trace::pan_deg`] keeps (one minute at 50 Hz).
pub const TRACE_TICKS: usize = 3000;

fn take(counter: &AtomicU32) -> bool {
    counter
        .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |n| n.checked_sub(1))
        .is_ok()
}

fn run(mut master: TTYPort, faults: &Faults) -> Trace {
    let mut model = FirmwareModel::new(Dynamics::default());
    let tick = Duration::from_secs_f64(model.dynamics.tick_s());
    let mut trace = Trace::default();
    let mut buf = Vec::new();
    let mut next = Instant::now() + tick;
    loop {
        if faults.stop.load(Ordering::SeqCst) || faults.vanish.load(Ordering::SeqCst) {
            return trace;
        }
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
            for frame in take_frames(&mut buf) {
                let Frame::Message(m) = frame else { continue };
                if trace.messages.len() >= TRACE_TICKS {
                    trace.messages.drain(..TRACE_TICKS / 2);
                }
                trace
                    .messages
                    .push(String::from_utf8_lossy(&m).trim().to_owned());
                match TurretCommand::parse(&m) {
                    Some(TurretCommand::Target { pan_deg, tilt_deg }) => {
                        model.command(pan_deg, tilt_deg);
                    }
                    Some(TurretCommand::Jump { pan_deg }) => {
                        model.jump_pan(pan_deg);
                    }
                    Some(TurretCommand::Reset) => model.reset(),
                    None => {}
                }
            }
            continue;
        }
        next += tick;
        if next < now {
            next = now + tick;
        }
        model.tick();
        if trace.pan_deg.len() >= TRACE_TICKS {
            trace.pan_deg.drain(..TRACE_TICKS / 2);
        }
        trace.pan_deg.push(model.pan_deg);
        if faults.silent.load(Ordering::SeqCst) {
            continue;
        }
        let report = format_report(model.pan_deg, model.tilt_deg).into_bytes();
        let mut pieces: Vec<Vec<u8>> = Vec::new();
        if faults.garbage_only.load(Ordering::SeqCst) {
            pieces.push(b"\x7f#@!~x;".to_vec());
        } else if take(&faults.garbage_bursts) {
            let mut g = b"\x00\xff\x13junk;12x,;999,999;,;\r\n".to_vec();
            g.extend_from_slice(&report);
            pieces.push(g);
        } else if take(&faults.partial) {
            let mut first = b"17\r\n".to_vec();
            let half = report.len() / 2;
            first.extend_from_slice(&report[..half]);
            pieces.push(first);
            pieces.push(report[half..].to_vec());
        } else {
            pieces.push(report);
        }
        let _ = master.set_timeout(Duration::from_millis(5));
        let last = pieces.len() - 1;
        for (i, p) in pieces.into_iter().enumerate() {
            match master.write_all(&p) {
                // A client that does not read fills the buffer: the report is lost, as
                // on a real UART.
                Ok(()) => {}
                Err(e) if e.kind() == io::ErrorKind::TimedOut => {}
                Err(_) => return trace,
            }
            if i < last {
                std::thread::sleep(Duration::from_millis(4));
            }
        }
    }
}

/// The serial driver talking to an emulator it started itself: `[… turret] backend =
/// "serial"` with `emulator = true`, the rig's hardware-in-the-loop simulation. Every
/// byte goes through the real driver and a real pseudo-terminal; only the servos are
/// simulated.
pub struct EmulatedTurret {
    // Field order: the driver closes its port before the emulator stops.
    driver: SerialTurret,
    emulator: Emulator,
}

impl EmulatedTurret {
    /// Starts an emulator and opens the driver on its pseudo-terminal (`config.port` is
    /// replaced by the pseudo-terminal's path).
    pub fn start(config: &SerialTurretConfig) -> Result<Self, TurretError> {
        let emulator = Emulator::start().map_err(|source| TurretError::Io {
            port: "a new pseudo-terminal for the turret emulator".to_owned(),
            source,
        })?;
        let driver = SerialTurret::open(SerialTurretConfig {
            port: emulator.path.clone(),
            emulator: false,
            ..config.clone()
        })?;
        Ok(Self { driver, emulator })
    }

    /// The emulator (its faults can be switched while it runs).
    pub fn emulator(&self) -> &Emulator {
        &self.emulator
    }
}

impl Turret for EmulatedTurret {
    fn name(&self) -> &str {
        "serial (emulated firmware)"
    }

    fn command(&mut self, pan_rad: f64, tilt_rad: f64) -> Result<(), TurretError> {
        self.driver.command(pan_rad, tilt_rad)
    }

    fn jump_pan(&mut self, pan_rad: f64) -> Result<(), TurretError> {
        self.driver.jump_pan(pan_rad)
    }

    fn reset(&mut self) -> Result<(), TurretError> {
        self.driver.reset()
    }

    fn state(&mut self) -> Result<TurretState, TurretError> {
        self.driver.state()
    }

    fn reconnect(&mut self) -> Result<(), TurretError> {
        self.driver.reconnect()
    }
}
