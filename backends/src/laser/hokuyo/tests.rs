//! The driver against an emulated URG-04LX on a pseudo-terminal made inside each test:
//! a named thread plays the firmware on the master side, the driver opens the slave by
//! its path exactly as it would open `/dev/ttyACM0`.
//!
//! Reconnecting after the port vanished cannot reuse the old path (the kernel frees
//! `/dev/pts/N` when the master closes), so that test points the driver at a new pair
//! with [`HokuyoLaser::reconnect_to`]; reconnecting to the *same* path is tested after a
//! silent spell, with the emulator still there.

use std::io::{Read, Write};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;

use serialport::{SerialPort, TTYPort};

use super::*;
use crate::laser::conformance::laser_conformance;

/// What the emulator does with one `GD` request (in order; `Good` after the list).
#[derive(Clone, Copy, Debug, PartialEq)]
enum Fault {
    Good,
    /// One data line's checksum is wrong.
    BadChecksum,
    /// Garbage bytes and a stale, truncated reply before the real one.
    Garbage,
    /// One data line is cut short (still terminated by a newline).
    TruncatedLine,
    /// The reply stops in the middle of a line, then a complete reply to the same
    /// request follows (a glitch and a retransmission).
    CutThenGood,
    /// No answer at all.
    Silent,
    /// The emulator exits (the port vanishes) without answering.
    Vanish,
    /// Status `50` (a hardware error).
    HardwareError,
}

/// The ranges (mm) the emulator reports for scan `k`: a smooth profile with some error
/// codes (< 20) and some values beyond `DMAX`.
fn ranges_mm(k: u32, n: usize) -> Vec<u32> {
    (0..n as u32)
        .map(|i| match (i + k) % 97 {
            0 => 0,
            1 => 16,
            2 => 5601 + i,
            _ => 20 + (i * 37 + k * 101) % 5581,
        })
        .collect()
}

/// The expected decoded ranges of [`ranges_mm`].
fn expected_m(k: u32, n: usize) -> Vec<f32> {
    ranges_mm(k, n)
        .into_iter()
        .map(|mm| {
            if mm < 20 {
                f32::NAN
            } else if mm > 5600 {
                f32::INFINITY
            } else {
                mm as f32 / 1000.0
            }
        })
        .collect()
}

fn with_sum(body: &[u8]) -> Vec<u8> {
    let mut l = body.to_vec();
    l.push(checksum(body));
    l.push(b'\n');
    l
}

fn kv(key: &str, value: &str) -> Vec<u8> {
    let body = format!("{key}:{value}");
    let mut l = format!("{body};").into_bytes();
    l.push(checksum(body.as_bytes()));
    l.push(b'\n');
    l
}

/// A full reply: echo, status, payload lines (already terminated), blank line.
fn reply(echo: &str, status: &str, payload: &[Vec<u8>]) -> Vec<u8> {
    let mut out = format!("{echo}\n").into_bytes();
    out.extend(with_sum(status.as_bytes()));
    for l in payload {
        out.extend_from_slice(l);
    }
    out.push(b'\n');
    out
}

/// The data lines of a `GD` reply: the encoded values in lines of 64 characters.
fn data_lines(values: &[u32]) -> Vec<Vec<u8>> {
    let data: Vec<u8> = values.iter().flat_map(|&v| encode(v, 3)).collect();
    data.chunks(64).map(with_sum).collect()
}

struct Emulator {
    handle: JoinHandle<Vec<String>>,
    stop: Arc<AtomicBool>,
}

impl Emulator {
    /// Stops the emulator and returns the commands it received.
    fn finish(self) -> Vec<String> {
        self.stop.store(true, Ordering::SeqCst);
        self.handle.join().unwrap()
    }
}

/// Plays a URG-04LX on `master`. It keeps the master open until told to stop or the
/// client side is gone (serialport's BrokenPipe pitfall: closing right after a reply
/// loses the reply).
fn emulate(mut master: TTYPort, faults: Vec<Fault>) -> Emulator {
    let stop = Arc::new(AtomicBool::new(false));
    let stop2 = stop.clone();
    let handle = std::thread::Builder::new()
        .name("urg-04lx-emulator".to_owned())
        .spawn(move || {
            master.set_timeout(Duration::from_millis(20)).unwrap();
            let mut seen = Vec::new();
            let mut buf = Vec::new();
            let mut scan_no = 0u32;
            while !stop2.load(Ordering::SeqCst) {
                let mut chunk = [0u8; 256];
                match master.read(&mut chunk) {
                    Ok(n) => buf.extend_from_slice(&chunk[..n]),
                    Err(e) if e.kind() == io::ErrorKind::TimedOut => continue,
                    Err(_) => break,
                }
                while let Some(pos) = buf.iter().position(|&b| b == b'\n') {
                    let line: Vec<u8> = buf.drain(..=pos).collect();
                    let cmd = String::from_utf8_lossy(&line[..line.len() - 1]).into_owned();
                    seen.push(cmd.clone());
                    let out = match cmd.get(..2).unwrap_or_default() {
                        "SC" => format!("{cmd}\n0\n\n").into_bytes(),
                        "VV" => reply(
                            &cmd,
                            "00",
                            &[
                                kv("VEND", "Hokuyo Automatic Co.,Ltd."),
                                kv("PROD", "SOKUIKI Sensor URG-04LX"),
                                kv("FIRM", "3.4.03(17/Dec./2012)"),
                                kv("PROT", "SCIP 2.0"),
                                kv("SERI", "H1234567"),
                            ],
                        ),
                        "PP" => reply(
                            &cmd,
                            "00",
                            &[
                                kv("MODL", "URG-04LX(Hokuyo Automatic Co.,Ltd.)"),
                                kv("DMIN", "20"),
                                kv("DMAX", "5600"),
                                kv("ARES", "1024"),
                                kv("AMIN", "44"),
                                kv("AMAX", "725"),
                                kv("AFRT", "384"),
                                kv("SCAN", "600"),
                            ],
                        ),
                        "II" => reply(
                            &cmd,
                            "00",
                            &[kv("LASR", "OFF"), kv("STAT", "Sensor works well.")],
                        ),
                        "BM" => reply(&cmd, "00", &[]),
                        "GD" => {
                            let fault =
                                faults.get(scan_no as usize).copied().unwrap_or(Fault::Good);
                            let first: usize = cmd[2..6].parse().unwrap();
                            let last: usize = cmd[6..10].parse().unwrap();
                            let values = ranges_mm(scan_no, last - first + 1);
                            scan_no += 1;
                            let mut payload = vec![with_sum(&encode(1000 + scan_no * 100, 4))];
                            payload.extend(data_lines(&values));
                            let good = reply(&cmd, "00", &payload);
                            match fault {
                                Fault::Good => good,
                                Fault::BadChecksum => {
                                    let mut p = payload.clone();
                                    let l = &mut p[3];
                                    let at = l.len() - 2;
                                    l[at] = if l[at] == b'0' { b'1' } else { b'0' };
                                    reply(&cmd, "00", &p)
                                }
                                Fault::Garbage => {
                                    let mut out =
                                        b"\x00\xff\x13junk\r\n0m2\nGD0044072501;w99999\n00P\n"
                                            .to_vec();
                                    out.extend_from_slice(b"zz");
                                    out.extend(good);
                                    out
                                }
                                Fault::TruncatedLine => {
                                    let mut p = payload.clone();
                                    p[2].drain(10..40);
                                    reply(&cmd, "00", &p)
                                }
                                Fault::CutThenGood => {
                                    let mut out = good.clone();
                                    out.truncate(200);
                                    out.extend(good);
                                    out
                                }
                                Fault::Silent => Vec::new(),
                                Fault::Vanish => return seen,
                                Fault::HardwareError => reply(&cmd, "50", &[]),
                            }
                        }
                        _ => reply(&cmd, "0E", &[]),
                    };
                    if master
                        .write_all(&out)
                        .and_then(|()| master.flush())
                        .is_err()
                    {
                        return seen;
                    }
                }
            }
            seen
        })
        .unwrap();
    Emulator { handle, stop }
}

fn config(port: &str) -> HokuyoConfig {
    HokuyoConfig {
        port: port.to_owned(),
        read_timeout_ms: 20,
        reply_timeout_ms: 300,
        ..HokuyoConfig::default()
    }
}

/// A pair, an emulator on its master and the slave's path (the slave stays open so
/// the pseudo-terminal lives as long as the test wants).
fn rig(faults: Vec<Fault>) -> (Emulator, TTYPort, String) {
    let (master, slave) = TTYPort::pair().unwrap();
    let name = slave.name().unwrap();
    (emulate(master, faults), slave, name)
}

fn assert_scan(s: &LaserScan, k: u32) {
    let want = expected_m(k, 682);
    assert_eq!(s.ranges_m.len(), want.len());
    for (i, (got, want)) in s.ranges_m.iter().zip(&want).enumerate() {
        assert!(
            got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()),
            "scan {k} beam {i}: {got} != {want}"
        );
    }
}

#[test]
fn encoding_round_trips() {
    assert_eq!(checksum(b"00"), b'P');
    assert_eq!(checksum(b"DMIN:20"), b'4');
    for v in [0, 1, 20, 5600, 262_143] {
        assert_eq!(decode(&encode(v, 3)), Some(v));
    }
    assert_eq!(decode(&encode(16_000_000, 4)), Some(16_000_000));
    assert_eq!(decode(b"0m2"), Some(0b000000_111101_000010));
    assert_eq!(decode(b"0\x7f2"), None);
}

#[test]
fn handshake_and_good_scans_decode_exactly() {
    let (emu, slave, name) = rig(vec![]);
    let mut l = HokuyoLaser::open(config(&name)).unwrap();
    assert_eq!(l.info().model, "SOKUIKI Sensor URG-04LX");
    assert_eq!(l.info().serial, "H1234567");
    assert_eq!(l.info().beam_count, 682);
    let urg = LaserInfo::urg_04lx();
    assert!((l.info().angle_min_rad - urg.angle_min_rad).abs() < 1e-12);
    assert!((l.info().angle_increment_rad - urg.angle_increment_rad).abs() < 1e-12);
    assert_eq!(l.info().scan_rate_hz, 10.0);
    let scans = laser_conformance(&mut l, 3);
    for (k, s) in scans.iter().enumerate() {
        assert_scan(s, k as u32);
    }
    assert_eq!(l.last_device_stamp_ms(), Some(1300));
    drop(l);
    drop(slave);
    let seen = emu.finish();
    assert_eq!(&seen[..5], ["SCIP2.0", "VV", "PP", "II", "BM"]);
    assert_eq!(seen[5], "GD0044072501;w00001");
}

#[test]
fn a_bad_checksum_fails_one_scan_only() {
    let (emu, slave, name) = rig(vec![Fault::Good, Fault::BadChecksum, Fault::Good]);
    let mut l = HokuyoLaser::open(config(&name)).unwrap();
    assert_scan(&l.scan().unwrap(), 0);
    let err = l.scan().unwrap_err();
    assert!(matches!(err, LaserError::Checksum { .. }), "{err:?}");
    assert!(err.is_transient());
    assert_scan(&l.scan().unwrap(), 2);
    drop((l, slave));
    emu.finish();
}

#[test]
fn garbage_and_truncated_lines_are_survived() {
    let (emu, slave, name) = rig(vec![
        Fault::Garbage,
        Fault::TruncatedLine,
        Fault::CutThenGood,
        Fault::Good,
    ]);
    let mut l = HokuyoLaser::open(config(&name)).unwrap();
    // Garbage and a stale reply before the echo are skipped.
    assert_scan(&l.scan().unwrap(), 0);
    // A line cut short fails its checksum (or the length check), and only that scan.
    let err = l.scan().unwrap_err();
    assert!(
        matches!(
            err,
            LaserError::Checksum { .. } | LaserError::Protocol { .. }
        ),
        "{err:?}"
    );
    // A reply cut mid-line followed by a good one: the cut line merges with the next
    // echo, which ends it: the driver starts again there and reads the good reply.
    assert_scan(&l.scan().unwrap(), 2);
    assert_scan(&l.scan().unwrap(), 3);
    drop((l, slave));
    emu.finish();
}

#[test]
fn a_silent_device_times_out_within_the_deadline_and_reconnects() {
    let (emu, slave, name) = rig(vec![Fault::Silent]);
    let mut l = HokuyoLaser::open(config(&name)).unwrap();
    let t = Instant::now();
    let err = l.scan().unwrap_err();
    let waited = t.elapsed();
    assert!(matches!(err, LaserError::Timeout { .. }), "{err:?}");
    assert!(waited >= Duration::from_millis(290), "{waited:?}");
    assert!(waited < Duration::from_millis(600), "{waited:?}");
    // Reconnecting to the same path redoes the handshake.
    l.reconnect().unwrap();
    assert_scan(&l.scan().unwrap(), 1);
    drop((l, slave));
    let seen = emu.finish();
    assert_eq!(seen.iter().filter(|c| *c == "BM").count(), 2);
}

#[test]
fn a_hardware_error_status_is_reported() {
    let (emu, slave, name) = rig(vec![Fault::HardwareError]);
    let mut l = HokuyoLaser::open(config(&name)).unwrap();
    let err = l.scan().unwrap_err();
    assert!(
        matches!(&err, LaserError::Status { status, .. } if status == "50"),
        "{err:?}"
    );
    assert_scan(&l.scan().unwrap(), 1);
    drop((l, slave));
    emu.finish();
}

#[test]
fn a_vanished_port_is_disconnected_until_reconnected() {
    let (emu, slave, name) = rig(vec![Fault::Good, Fault::Vanish]);
    let mut l = HokuyoLaser::open(config(&name)).unwrap();
    assert_scan(&l.scan().unwrap(), 0);
    let t = Instant::now();
    let err = l.scan().unwrap_err();
    assert!(matches!(err, LaserError::Disconnected { .. }), "{err:?}");
    assert!(
        t.elapsed() < Duration::from_millis(300),
        "{:?}",
        t.elapsed()
    );
    assert!(!err.is_transient());
    assert!(!l.is_connected());
    emu.finish();
    drop(slave);
    // Still disconnected, without touching the port.
    assert!(matches!(
        l.scan().unwrap_err(),
        LaserError::Disconnected { .. }
    ));
    // The old pseudo-terminal is gone: reconnecting there fails clearly.
    let err = l.reconnect().unwrap_err();
    assert!(
        matches!(
            err,
            LaserError::Open { .. } | LaserError::Disconnected { .. } | LaserError::Timeout { .. }
        ),
        "{err:?}"
    );
    // A new device (a new pair) under another path.
    let (emu2, slave2, name2) = rig(vec![]);
    l.reconnect_to(name2.clone()).unwrap();
    assert!(l.is_connected());
    assert_eq!(l.config().port, name2);
    assert_scan(&l.scan().unwrap(), 0);
    drop((l, slave2));
    emu2.finish();
}

#[test]
fn bad_configs_are_rejected() {
    for c in [
        HokuyoConfig {
            baud: 0,
            ..HokuyoConfig::default()
        },
        HokuyoConfig {
            cluster: 0,
            ..HokuyoConfig::default()
        },
        HokuyoConfig {
            reply_timeout_ms: 0,
            ..HokuyoConfig::default()
        },
    ] {
        assert!(matches!(
            HokuyoLaser::open(c),
            Err(LaserError::InvalidConfig { .. })
        ));
    }
}

/// The conformance suite on a real scanner: `WAYMARK_HOKUYO_PORT=/dev/ttyACM0 cargo
/// test -p waymark-backends -- --ignored real_urg`.
#[test]
#[ignore = "needs a URG-04LX on WAYMARK_HOKUYO_PORT"]
fn real_urg_04lx_conformance() {
    let port = std::env::var("WAYMARK_HOKUYO_PORT").unwrap_or_else(|_| "/dev/ttyACM0".into());
    let mut l = HokuyoLaser::open(HokuyoConfig {
        port,
        ..HokuyoConfig::default()
    })
    .unwrap();
    laser_conformance(&mut l, 10);
}
