//! The turret firmware emulated on a pseudo-terminal, for the tests: a named thread on
//! the master side runs the [`FirmwareModel`] (the same limits and P-controller as the
//! sim backend), parses commands with [`TurretCommand::parse`] and sends a
//! [`format_report`] every control tick (50 Hz). The driver opens the slave by its path,
//! exactly as it would open `/dev/ttyUSB0`.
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

use super::serial::{Frame, TurretCommand, format_report, take_frames};
use super::{Dynamics, FirmwareModel};

/// Faults to inject, switched while the emulator runs.
#[derive(Debug, Default)]
pub(crate) struct Faults {
    /// The next `n` reports come with garbage bytes and broken messages before them.
    pub(crate) garbage_bursts: AtomicU32,
    /// The next `n` reports are each preceded by a cut-short report and written in two
    /// pieces a few milliseconds apart.
    pub(crate) partial: AtomicU32,
    /// No reports at all while set (the controller keeps running).
    pub(crate) silent: AtomicBool,
    /// Garbage instead of every report while set.
    pub(crate) garbage_only: AtomicBool,
    /// The emulator exits and closes the master: the port vanishes.
    pub(crate) vanish: AtomicBool,
    stop: AtomicBool,
}

/// What the emulator saw and did.
#[derive(Debug, Default)]
pub(crate) struct Trace {
    /// Every message received, as text (without the `;`).
    pub(crate) messages: Vec<String>,
    /// The pan after every control tick, firmware degrees.
    pub(crate) pan_deg: Vec<f64>,
}

/// A running emulator and the slave side of its pseudo-terminal.
pub(crate) struct Emulator {
    /// Switch faults here.
    pub(crate) faults: Arc<Faults>,
    /// The slave's path, for the driver to open.
    pub(crate) path: String,
    handle: JoinHandle<Trace>,
    // Held so that the path lives as long as the emulator.
    _slave: TTYPort,
}

impl Emulator {
    /// A new pseudo-terminal with the firmware at home on its master.
    pub(crate) fn start() -> Self {
        let (master, slave) = TTYPort::pair().expect("no pseudo-terminal");
        let path = slave.name().expect("the slave has no name");
        let faults = Arc::new(Faults::default());
        let f = faults.clone();
        let handle = std::thread::Builder::new()
            .name("turret-firmware-emulator".to_owned())
            .spawn(move || run(master, &f))
            .expect("cannot spawn the emulator");
        Self {
            faults,
            path,
            handle,
            _slave: slave,
        }
    }

    /// Stops the emulator (if it has not vanished) and returns its trace.
    pub(crate) fn finish(self) -> Trace {
        self.faults.stop.store(true, Ordering::SeqCst);
        self.handle.join().expect("the emulator panicked")
    }
}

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
