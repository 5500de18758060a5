//! The driver against the emulated firmware ([`crate::turret::firmware`]) on a
//! pseudo-terminal made inside each test.
//!
//! Reconnecting after the port vanished cannot reuse the old path (the kernel frees
//! `/dev/pts/N` when the master closes), so that test points the driver at a new
//! emulator with [`SerialTurret::reconnect_to`].

use std::sync::atomic::Ordering;

use super::*;
use crate::turret::conformance::{poll_until, turret_conformance};
use crate::turret::firmware::Emulator;

const DEG: f64 = std::f64::consts::PI / 180.0;

fn open(path: &str) -> SerialTurret {
    SerialTurret::open(SerialTurretConfig {
        port: path.to_owned(),
        report_timeout_ms: 200,
        ..SerialTurretConfig::default()
    })
    .unwrap()
}

fn sleep(dt_s: f64) {
    std::thread::sleep(Duration::from_secs_f64(dt_s));
}

/// Polls for up to `limit_s` until `done`; returns the states and the wall time taken.
fn wait_for(
    t: &mut SerialTurret,
    limit_s: f64,
    done: &mut dyn FnMut(&TurretState) -> bool,
) -> (Vec<TurretState>, f64) {
    let started = Instant::now();
    let seen = poll_until(t, &mut sleep, limit_s, done);
    (seen, started.elapsed().as_secs_f64())
}

#[test]
fn wire_format() {
    let c = TurretCommand::Target {
        pan_deg: 215.0,
        tilt_deg: -12.54,
    };
    assert_eq!(c.to_wire(), "215.0,-12.5;\n");
    assert_eq!(TurretCommand::Jump { pan_deg: 90.0 }.to_wire(), "J90.0;\n");
    assert_eq!(TurretCommand::Reset.to_wire(), "R;\n");
    assert_eq!(
        TurretCommand::parse(b" 370,0"),
        Some(TurretCommand::Target {
            pan_deg: 370.0,
            tilt_deg: 0.0
        })
    );
    assert_eq!(
        TurretCommand::parse(b"J12.5"),
        Some(TurretCommand::Jump { pan_deg: 12.5 })
    );
    assert_eq!(TurretCommand::parse(b"R"), Some(TurretCommand::Reset));
    assert_eq!(TurretCommand::parse(b"NaN,0"), None);
    assert_eq!(TurretCommand::parse(b"x"), None);
    assert_eq!(format_report(179.94, 0.0), "179.9,0.0;\r\n");
    assert_eq!(parse_report(b"179.9,0.0"), Some((179.9, 0.0)));
    assert_eq!(parse_report(b"9.5,-70.5"), Some((10.0, -70.0)));
    assert_eq!(parse_report(b"999,999"), None);
    assert_eq!(parse_report(b"12x,"), None);
    assert_eq!(parse_report(b"\xff180,0"), None);
}

#[test]
fn frames_are_split_and_reassembled() {
    let mut buf = b"180.0,0.0;\r\n17\r\n179".to_vec();
    let f = take_frames(&mut buf);
    assert_eq!(
        f,
        vec![
            Frame::Message(b"180.0,0.0".to_vec()),
            Frame::Broken(b"17".to_vec())
        ]
    );
    assert_eq!(buf, b"179");
    buf.extend_from_slice(b".5,1.0;");
    assert_eq!(
        take_frames(&mut buf),
        vec![Frame::Message(b"179.5,1.0".to_vec())]
    );
    assert!(buf.is_empty());
    let mut buf = vec![b'x'; MAX_MESSAGE_LEN + 1];
    assert!(matches!(take_frames(&mut buf)[..], [Frame::Broken(_)]));
    assert!(buf.is_empty());
}

#[test]
fn serial_conformance_against_the_emulated_firmware() {
    let emu = Emulator::start().unwrap();
    let mut t = open(&emu.path);
    turret_conformance(&mut t, &mut sleep);
    drop(t);
    let trace = emu.finish();
    // What went over the wire, in order (the jump and the clamped targets included).
    assert_eq!(
        trace.messages,
        vec!["210.0,20.0", "350.0,90.0", "J135.0", "R"],
        "{:?}",
        trace.messages
    );
}

#[test]
fn serial_a_90_degree_step_settles_within_1_degree_in_under_a_second() {
    let emu = Emulator::start().unwrap();
    let mut t = open(&emu.path);
    assert!(t.state().unwrap().pan_rad.abs() < 1e-9);
    t.command(90.0 * DEG, 0.0).unwrap();
    let (seen, took_s) = wait_for(&mut t, 2.0, &mut |s| {
        (s.pan_rad - 90.0 * DEG).abs() <= 1.001 * DEG
    });
    let last = seen.last().unwrap();
    assert!((last.pan_rad - 90.0 * DEG).abs() <= 1.001 * DEG, "{last:?}");
    eprintln!("90° step: within 1° after {took_s:.3} s wall time");
    assert!(took_s < 1.0, "{took_s} s");
    // No overshoot: the P-controller approaches from one side.
    assert!(seen.iter().all(|s| s.pan_rad <= 90.0 * DEG + 1e-9));
    drop(t);
    emu.finish();
}

#[test]
fn serial_the_long_way_round_from_350_to_370() {
    let emu = Emulator::start().unwrap();
    let mut t = open(&emu.path);
    // Firmware 350° (pan +170°) …
    t.command(170.0 * DEG, 0.0).unwrap();
    let (seen, _) = wait_for(&mut t, 3.0, &mut |s| s.settled);
    assert!(seen.last().unwrap().settled);
    // … then 370° (pan 190°): becomes 10° (pan −170°), 340° back through ahead.
    t.command(190.0 * DEG, 0.0).unwrap();
    let (seen, took_s) = wait_for(&mut t, 3.0, &mut |s| s.settled);
    let last = seen.last().unwrap();
    assert!((last.target_pan_rad + 170.0 * DEG).abs() < 1e-9, "{last:?}");
    assert!(
        (last.pan_rad + 170.0 * DEG).abs() <= 1.001 * DEG,
        "{last:?}"
    );
    assert!(seen.windows(2).all(|w| w[1].pan_rad <= w[0].pan_rad + 1e-9));
    assert!(seen.iter().any(|s| s.pan_rad.abs() <= 6.0 * DEG));
    eprintln!("350° → 370°: settled at 10° after {took_s:.3} s wall time");
    assert!(took_s < 2.0, "{took_s} s");
    drop(t);
    let trace = emu.finish();
    assert_eq!(trace.messages, vec!["350.0,0.0", "10.0,0.0"]);
    // The firmware itself went through 180° and never left 10° … 350°.
    assert!(trace.pan_deg.iter().any(|p| (p - 180.0).abs() <= 3.0));
    assert!(trace.pan_deg.iter().all(|p| (10.0..=350.0).contains(p)));
}

#[test]
fn serial_firmware_wraps_a_raw_370_itself() {
    // A host that does not limit (the paper's host sent 370): the firmware wraps.
    let emu = Emulator::start().unwrap();
    let mut raw = serialport::new(&emu.path, 115_200)
        .timeout(Duration::from_millis(20))
        .open()
        .unwrap();
    raw.write_all(b"370,120;\n").unwrap();
    drop(raw); // the driver opens the port exclusively
    let mut t = open(&emu.path);
    let (seen, _) = wait_for(&mut t, 3.0, &mut |s| {
        (s.pan_rad + 170.0 * DEG).abs() <= 0.1 * DEG && (s.tilt_rad - 90.0 * DEG).abs() <= 0.1 * DEG
    });
    let last = seen.last().unwrap();
    assert!((last.pan_rad + 170.0 * DEG).abs() <= 0.1 * DEG, "{last:?}");
    assert!((last.tilt_rad - 90.0 * DEG).abs() <= 0.1 * DEG, "{last:?}");
    drop(t);
    emu.finish();
}

#[test]
fn serial_garbage_and_partial_lines_are_survived() {
    let emu = Emulator::start().unwrap();
    let mut t = open(&emu.path);
    t.state().unwrap();
    emu.faults.garbage_bursts.store(10, Ordering::SeqCst);
    emu.faults.partial.store(10, Ordering::SeqCst);
    t.command(-60.0 * DEG, -30.0 * DEG).unwrap();
    let (seen, _) = wait_for(&mut t, 3.0, &mut |s| {
        s.settled
            && emu.faults.garbage_bursts.load(Ordering::SeqCst) == 0
            && emu.faults.partial.load(Ordering::SeqCst) == 0
    });
    let last = seen.last().unwrap();
    assert!(last.settled, "{last:?}");
    assert!((last.pan_rad + 60.0 * DEG).abs() <= 1.001 * DEG);
    // Each burst holds 4 garbled messages, each partial report one cut-short line.
    assert!(t.garbage_count() >= 40, "{}", t.garbage_count());
    drop(t);
    emu.finish();
}

#[test]
fn serial_a_silent_device_times_out_within_the_deadline() {
    let emu = Emulator::start().unwrap();
    let mut t = open(&emu.path);
    t.state().unwrap();
    emu.faults.silent.store(true, Ordering::SeqCst);
    let silent_since = Instant::now();
    let err = loop {
        match t.state() {
            Ok(_) => sleep(0.01),
            Err(e) => break e,
        }
        assert!(
            silent_since.elapsed() < Duration::from_secs(2),
            "no timeout"
        );
    };
    let took = silent_since.elapsed();
    assert!(matches!(err, TurretError::Timeout { .. }), "{err:?}");
    assert!(err.is_transient());
    // At most the deadline (200 ms) after the last report, plus scheduling slack.
    assert!(took <= Duration::from_millis(300), "{took:?}");
    assert!(took >= Duration::from_millis(150), "{took:?}");
    eprintln!("silent device: {err} after {took:?}");
    // Commands still go out; when it talks again, all is well.
    t.command(0.0, 10.0 * DEG).unwrap();
    emu.faults.silent.store(false, Ordering::SeqCst);
    let (seen, _) = wait_for(&mut t, 2.0, &mut |s| s.settled);
    assert!(seen.last().unwrap().settled);
    drop(t);
    emu.finish();
}

#[test]
fn serial_persistent_garbage_is_a_protocol_error() {
    let emu = Emulator::start().unwrap();
    emu.faults.garbage_only.store(true, Ordering::SeqCst);
    let mut t = open(&emu.path);
    let err = t.state().unwrap_err();
    assert!(
        matches!(&err, TurretError::Protocol { line } if line.contains("#@!~x")),
        "{err:?}"
    );
    assert!(err.is_transient());
    emu.faults.garbage_only.store(false, Ordering::SeqCst);
    assert!(t.state().is_ok());
    drop(t);
    emu.finish();
}

#[test]
fn serial_a_vanished_port_is_disconnected_then_reconnects_to_a_new_one() {
    let emu = Emulator::start().unwrap();
    let mut t = open(&emu.path);
    t.state().unwrap();
    emu.faults.vanish.store(true, Ordering::SeqCst);
    let old_path = emu.path.clone();
    emu.finish();
    let err = loop {
        match t.state() {
            Ok(_) => sleep(0.01),
            Err(e) => break e,
        }
    };
    assert!(matches!(err, TurretError::Disconnected { .. }), "{err:?}");
    assert!(!err.is_transient());
    assert!(err.to_string().ends_with(&old_path), "{err}");
    assert!(!t.is_connected());
    // Every call now fails the same way, without touching the port.
    assert!(matches!(
        t.command(0.0, 0.0),
        Err(TurretError::Disconnected { .. })
    ));
    assert!(matches!(t.state(), Err(TurretError::Disconnected { .. })));
    // The old path is gone: reconnecting there is an error, not a panic.
    assert!(t.reconnect().is_err());
    let emu = Emulator::start().unwrap();
    t.reconnect_to(emu.path.clone()).unwrap();
    assert!(t.is_connected());
    t.command(45.0 * DEG, 0.0).unwrap();
    let (seen, _) = wait_for(&mut t, 2.0, &mut |s| s.settled);
    assert!((seen.last().unwrap().pan_rad - 45.0 * DEG).abs() <= 1.001 * DEG);
    drop(t);
    emu.finish();
}

#[test]
fn serial_invalid_config_is_refused() {
    let err = SerialTurret::open(SerialTurretConfig {
        baud: 0,
        ..SerialTurretConfig::default()
    })
    .unwrap_err();
    assert!(matches!(err, TurretError::InvalidConfig { .. }), "{err:?}");
}

/// The conformance suite on a real turret: `WAYMARK_TURRET_PORT=/dev/ttyUSB0 cargo
/// test -p waymark-backends -- --ignored real_turret`. It moves the turret.
#[test]
#[ignore = "needs the turret on WAYMARK_TURRET_PORT"]
fn real_turret_conformance() {
    let port = std::env::var("WAYMARK_TURRET_PORT").unwrap_or_else(|_| "/dev/ttyUSB0".into());
    let mut t = SerialTurret::open(SerialTurretConfig {
        port,
        ..SerialTurretConfig::default()
    })
    .unwrap();
    turret_conformance(&mut t, &mut sleep);
}
