//! Replay of a CARMEN laser log (`FLASER` / `ROBOTLASER1` with corrected poses) as a
//! [`Laser`]: recorded mapping runs go through the same code as a live scanner.
//!
//! The log is read whole when the backend opens (gzip or plain text, told apart by the
//! gzip magic bytes) and parsed by [`waymark_maps::carmen`]: corrupt laser lines are
//! skipped and counted ([`CarmenLaser::skipped_lines`]), never fatal. Each
//! [`Laser::scan`] returns the next scan; after the last one the backend answers
//! [`LaserError::EndOfLog`]. [`CarmenLaser::next_posed`] gives the scan together with
//! its logged pose (`world_from_laser`), which is what mapping with known poses needs.
//!
//! Conventions, so replayed scans satisfy the [`Laser`] contract:
//! - the scanner's geometry ([`Laser::info`]) is the first scan's (FLASER: 180° from −90°,
//!   the step inferred from the beam count); a later scan with another beam count is
//!   skipped and counted;
//! - a reading below 1 cm is "no echo" (`NaN`; SICK scanners log 0 for it), a reading at
//!   or beyond 81.9 m (the SICK LMS's largest value) is "no return" (`INFINITY`);
//! - stamps are the log's IPC timestamps, made non-decreasing (a stamp earlier than the
//!   previous one is raised to it and counted); with `realtime` the replay waits between
//!   scans as long as the log did, otherwise it runs as fast as the caller reads.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use waymark_maps::carmen::{self, CarmenScan, SkippedLine};
use waymark_maps::pose::Pose2;

use super::{Laser, LaserError, LaserInfo, LaserScan};

/// The shortest range a replayed scan reports, metres: below it a reading is no echo.
pub const CARMEN_RANGE_MIN_M: f32 = 0.01;
/// The longest range a replayed scan reports, metres: a reading at or beyond it is no
/// return (the SICK LMS's largest value, 81.91 m).
pub const CARMEN_RANGE_MAX_M: f32 = 81.9;

/// Settings of the replay backend: `[laser] backend = "carmen"`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CarmenLaserConfig {
    /// The log file (`.log` or `.log.gz`).
    pub path: PathBuf,
    /// Wait between scans as long as the log did (default false: as fast as read).
    pub realtime: bool,
}

impl Default for CarmenLaserConfig {
    fn default() -> Self {
        Self {
            path: PathBuf::from("log.gz"),
            realtime: false,
        }
    }
}

/// A CARMEN log replayed as a laser (see the module docs).
#[derive(Debug)]
pub struct CarmenLaser {
    config: CarmenLaserConfig,
    scans: Vec<CarmenScan>,
    skipped: Vec<SkippedLine>,
    ignored_lines: usize,
    next: usize,
    info: LaserInfo,
    last_stamp_s: f64,
    other_beam_count: usize,
    stamps_raised: usize,
    started: Option<(Instant, f64)>,
}

impl CarmenLaser {
    /// Reads and parses the log. Errors: the file cannot be read, is a corrupt gzip
    /// file, or holds no laser scan.
    pub fn open(config: CarmenLaserConfig) -> Result<Self, LaserError> {
        let bytes = read_log(&config.path)?;
        let text = String::from_utf8_lossy(&bytes);
        Self::from_text(config, &text)
    }

    /// Parses a log already in memory (`config.path` only names it in messages).
    pub fn from_text(config: CarmenLaserConfig, text: &str) -> Result<Self, LaserError> {
        let log = carmen::parse_log(text);
        let Some(first) = log.scans.first() else {
            return Err(LaserError::Replay {
                path: config.path.display().to_string(),
                reason: format!(
                    "no laser scans (FLASER or ROBOTLASER1 lines); {} corrupt laser lines",
                    log.skipped.len()
                ),
                source: None,
            });
        };
        let info = LaserInfo {
            vendor: "CARMEN log".to_owned(),
            model: file_name(&config.path),
            firmware: String::new(),
            serial: String::new(),
            range_min_m: CARMEN_RANGE_MIN_M,
            range_max_m: CARMEN_RANGE_MAX_M,
            angle_min_rad: first.scan.angle_min_rad,
            angle_increment_rad: first.scan.angle_increment_rad,
            beam_count: first.scan.ranges_m.len(),
            scan_rate_hz: scan_rate_hz(&log.scans),
        };
        Ok(Self {
            config,
            scans: log.scans,
            skipped: log.skipped,
            ignored_lines: log.ignored_lines,
            next: 0,
            info,
            last_stamp_s: f64::NEG_INFINITY,
            other_beam_count: 0,
            stamps_raised: 0,
            started: None,
        })
    }

    /// The laser lines of the log skipped as corrupt.
    pub fn skipped_lines(&self) -> &[SkippedLine] {
        &self.skipped
    }

    /// Lines of the log that are not laser messages (other messages, comments).
    pub fn ignored_lines(&self) -> usize {
        self.ignored_lines
    }

    /// Scans in the log (replayed or not).
    pub fn len(&self) -> usize {
        self.scans.len()
    }

    /// True if the log has no scan (never: [`CarmenLaser::open`] refuses such a log).
    pub fn is_empty(&self) -> bool {
        self.scans.is_empty()
    }

    /// Scans skipped because their beam count differs from the first scan's.
    pub fn other_beam_count(&self) -> usize {
        self.other_beam_count
    }

    /// Stamps raised to keep them non-decreasing.
    pub fn stamps_raised(&self) -> usize {
        self.stamps_raised
    }

    /// The next scan with its logged pose (`world_from_laser`) and its line number, or
    /// `None` at the end of the log.
    pub fn next_posed(&mut self) -> Option<(LaserScan, Pose2, usize)> {
        while let Some(s) = self.scans.get(self.next) {
            self.next += 1;
            if s.scan.ranges_m.len() != self.info.beam_count {
                self.other_beam_count += 1;
                continue;
            }
            let stamp_s = if s.stamp_s < self.last_stamp_s {
                self.stamps_raised += 1;
                self.last_stamp_s
            } else {
                s.stamp_s
            };
            self.last_stamp_s = stamp_s;
            let (pose, line) = (s.world_from_laser, s.line);
            let ranges_m = s
                .scan
                .ranges_m
                .iter()
                .map(|&r| {
                    if r >= CARMEN_RANGE_MAX_M {
                        f32::INFINITY
                    } else if r.is_nan() || r < CARMEN_RANGE_MIN_M {
                        f32::NAN
                    } else {
                        r
                    }
                })
                .collect();
            let scan = LaserScan {
                stamp_s,
                angle_min_rad: self.info.angle_min_rad,
                angle_increment_rad: self.info.angle_increment_rad,
                ranges_m,
                range_min_m: self.info.range_min_m,
                range_max_m: self.info.range_max_m,
            };
            if self.config.realtime {
                self.wait_until(stamp_s);
            }
            return Some((scan, pose, line));
        }
        None
    }

    fn wait_until(&mut self, stamp_s: f64) {
        let (t0, s0) = *self.started.get_or_insert((Instant::now(), stamp_s));
        let due = Duration::from_secs_f64((stamp_s - s0).max(0.0));
        if let Some(rest) = due.checked_sub(t0.elapsed()) {
            std::thread::sleep(rest);
        }
    }
}

impl Laser for CarmenLaser {
    fn name(&self) -> &str {
        "carmen"
    }

    fn scan(&mut self) -> Result<LaserScan, LaserError> {
        self.next_posed()
            .map(|(scan, _, _)| scan)
            .ok_or_else(|| LaserError::EndOfLog {
                path: self.config.path.display().to_string(),
                scans: self.scans.len(),
            })
    }

    fn info(&self) -> &LaserInfo {
        &self.info
    }

    /// Rewinds to the first scan (a replay has no device to reopen).
    fn reconnect(&mut self) -> Result<(), LaserError> {
        self.next = 0;
        self.last_stamp_s = f64::NEG_INFINITY;
        self.started = None;
        Ok(())
    }
}

/// Reads a log file whole: gzip (by its magic bytes) is decompressed, anything else is
/// taken as text.
pub fn read_log(path: &Path) -> Result<Vec<u8>, LaserError> {
    let replay_error = |reason: &str| {
        let reason = reason.to_owned();
        move |source: std::io::Error| LaserError::Replay {
            path: path.display().to_string(),
            reason,
            source: Some(source),
        }
    };
    let raw = std::fs::read(path).map_err(replay_error("cannot read it"))?;
    if raw.len() < 2 || raw[0] != 0x1f || raw[1] != 0x8b {
        return Ok(raw);
    }
    let mut out = Vec::new();
    flate2::read::MultiGzDecoder::new(raw.as_slice())
        .read_to_end(&mut out)
        .map_err(replay_error("corrupt gzip file"))?;
    Ok(out)
}

fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// Scans per second over the log's timed span (10 Hz when the log has no timing).
fn scan_rate_hz(scans: &[CarmenScan]) -> f64 {
    match (scans.first(), scans.last()) {
        (Some(a), Some(b)) if b.stamp_s > a.stamp_s && scans.len() > 1 => {
            (scans.len() - 1) as f64 / (b.stamp_s - a.stamp_s)
        }
        _ => 10.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::laser::conformance::laser_conformance;
    use std::io::Write;

    fn line(n: usize, range: &str, x: f64, t: f64) -> String {
        let ranges = vec![range; n].join(" ");
        format!("FLASER {n} {ranges} {x} 0 0 {x} 0 0 {t} host {t}\n")
    }

    fn config(path: &Path) -> CarmenLaserConfig {
        CarmenLaserConfig {
            path: path.to_path_buf(),
            realtime: false,
        }
    }

    #[test]
    fn replays_a_log_through_the_laser_contract() {
        let mut text = String::from("# comment\nODOM 0 0 0 0 0 0 1 h 1\n");
        for k in 0..5 {
            text.push_str(&line(181, "2.5", k as f64 * 0.1, 1.0 + k as f64 * 0.1));
        }
        text.push_str("FLASER 181 1 2 3\n"); // corrupt: skipped, counted
        text.push_str(&line(181, "0.0", 1.0, 2.0)); // zero readings: no echo
        text.push_str(&line(181, "81.91", 1.0, 1.9)); // no return; stamp goes back
        text.push_str(&line(361, "2.0", 1.0, 2.1)); // other beam count: skipped
        let mut l = CarmenLaser::from_text(config(Path::new("syn.log")), &text).unwrap();
        assert_eq!(l.name(), "carmen");
        assert_eq!(l.info().beam_count, 181);
        assert!((l.info().angle_increment_rad.to_degrees() - 1.0).abs() < 1e-9);
        assert!((l.info().angle_min_rad.to_degrees() + 90.0).abs() < 1e-9);
        assert!((l.info().scan_rate_hz - 7.0 / 1.1).abs() < 1e-9);
        assert_eq!(l.skipped_lines().len(), 1);
        let scans = laser_conformance(&mut l, 7);
        assert!(scans[0].ranges_m.iter().all(|&r| r == 2.5));
        assert!(scans[5].ranges_m.iter().all(|r| r.is_nan()));
        assert!(scans[6].ranges_m.iter().all(|&r| r == f32::INFINITY));
        assert_eq!(scans[6].stamp_s, 2.0);
        assert_eq!(l.stamps_raised(), 1);
        let err = l.scan().unwrap_err();
        assert!(
            matches!(err, LaserError::EndOfLog { scans: 8, .. }),
            "{err}"
        );
        assert!(err.to_string().contains("syn.log"), "{err}");
        assert_eq!(l.other_beam_count(), 1);
        // Rewind.
        l.reconnect().unwrap();
        let (_, pose, line_no) = l.next_posed().unwrap();
        assert_eq!(line_no, 3);
        assert!(pose.translation.vector.norm() < 1e-12);
    }

    #[test]
    fn bad_files_are_clear_errors() {
        let dir = tempfile::tempdir().unwrap();
        let missing = CarmenLaser::open(config(&dir.path().join("nope.log.gz"))).unwrap_err();
        assert!(missing.to_string().contains("nope.log.gz"), "{missing}");
        assert!(
            format!("{missing:?}").contains("cannot read"),
            "{missing:?}"
        );
        // The operating system's error is kept as the source.
        let source = std::error::Error::source(&missing).expect("no source");
        assert_eq!(
            source.downcast_ref::<std::io::Error>().map(|e| e.kind()),
            Some(std::io::ErrorKind::NotFound)
        );
        let corrupt = dir.path().join("bad.log.gz");
        std::fs::write(&corrupt, [0x1f, 0x8b, 8, 0, 1, 2, 3]).unwrap();
        let e = CarmenLaser::open(config(&corrupt)).unwrap_err();
        assert!(format!("{e:?}").contains("corrupt gzip"), "{e:?}");
        let empty = dir.path().join("empty.log");
        std::fs::write(&empty, "# nothing\nFLASER 3 1\n").unwrap();
        let e = CarmenLaser::open(config(&empty)).unwrap_err();
        assert!(e.to_string().contains("empty.log"), "{e}");
        assert!(format!("{e:?}").contains("1 corrupt"), "{e:?}");
    }

    #[test]
    fn reads_gzip_and_replays_in_real_time() {
        let dir = tempfile::tempdir().unwrap();
        let mut text = String::new();
        for k in 0..3 {
            text.push_str(&line(180, "3.0", 0.0, 10.0 + k as f64 * 0.05));
        }
        let path = dir.path().join("syn.log.gz");
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        gz.write_all(text.as_bytes()).unwrap();
        std::fs::write(&path, gz.finish().unwrap()).unwrap();
        let mut l = CarmenLaser::open(CarmenLaserConfig {
            path,
            realtime: true,
        })
        .unwrap();
        let t0 = Instant::now();
        laser_conformance(&mut l, 3);
        assert!(
            t0.elapsed() >= Duration::from_millis(95),
            "{:?}",
            t0.elapsed()
        );
    }

    #[test]
    fn the_shared_aces_log_replays_whole() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../shared/data/carmen/aces-corrected.log.gz");
        if !path.exists() {
            eprintln!("skipping: {} is absent", path.display());
            return;
        }
        let mut l = CarmenLaser::open(config(&path)).unwrap();
        assert_eq!(l.len(), 440);
        let mut n = 0;
        while l.scan().is_ok() {
            n += 1;
        }
        assert_eq!(n + l.other_beam_count(), 440);
        assert_eq!(l.info().beam_count, 180);
    }
}
