//! CARMEN log parsing: laser scans with (corrected) poses.
//!
//! Two messages are read:
//!
//! - `FLASER n r1 … rn x y theta odom_x odom_y odom_theta ipc_timestamp hostname
//!   logger_timestamp`: `n` beams over 180°, right to left from −90°; the angular step is
//!   inferred from `n` (180 or 181 beams → 1°, 360 or 361 → 0.5°; in general 180°/n,
//!   or 180°/(n−1) for odd `n`). `x y theta` is the (corrected) laser pose.
//! - `ROBOTLASER1 type start_angle fov resolution max_range accuracy remission_mode n
//!   r1 … rn m rem1 … remm laser_x laser_y laser_theta robot_x robot_y robot_theta tv rv
//!   forward_safety side_safety turn_axis ipc_timestamp hostname logger_timestamp`.
//!
//! Other messages (`ODOM`, `PARAM`, comments, …) are ignored and counted. A laser line
//! that cannot be parsed (too short, wrong beam count, a non-number or a NaN pose) is
//! skipped and counted, never fatal. NaN or infinite *ranges* are kept: preprocessing
//! handles them.
//!
//! This module parses text; reading (and decompressing) the file is the caller's job.

use crate::pose::{Pose2, pose2};
use crate::scan::Scan2;

/// One laser scan of a log, with its pose.
#[derive(Clone, Debug, PartialEq)]
pub struct CarmenScan {
    /// The scan, right to left.
    pub scan: Scan2,
    /// The pose of the laser in the world (the log's corrected pose).
    pub world_from_laser: Pose2,
    /// The IPC timestamp, seconds.
    pub stamp_s: f64,
    /// The line number (1-based).
    pub line: usize,
}

/// A laser line that was skipped.
#[derive(Clone, Debug, PartialEq)]
pub struct SkippedLine {
    /// The line number (1-based).
    pub line: usize,
    /// Why it was skipped.
    pub reason: CarmenLineError,
}

/// Why a laser line could not be parsed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CarmenLineError {
    /// The line ends before a field.
    #[error("the line is too short: no `{0}`")]
    Missing(&'static str),
    /// A field is not a number (or is a NaN where one is not allowed).
    #[error("field `{field}` is not a valid number: `{text}`")]
    BadNumber {
        /// The field.
        field: &'static str,
        /// Its text (at most 32 characters).
        text: String,
    },
    /// The beam count does not match the line.
    #[error("beam count {declared} does not match the {found} values on the line")]
    BeamCount {
        /// The declared number of beams.
        declared: usize,
        /// Values found.
        found: usize,
    },
}

/// A parsed log.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CarmenLog {
    /// The laser scans, in log order.
    pub scans: Vec<CarmenScan>,
    /// Laser lines skipped as corrupt (all of them).
    pub skipped: Vec<SkippedLine>,
    /// Other lines (other messages, comments, blank lines).
    pub ignored_lines: usize,
}

/// Parses a whole log.
pub fn parse_log(text: &str) -> CarmenLog {
    let mut log = CarmenLog::default();
    for (k, line) in text.lines().enumerate() {
        match parse_line(line) {
            Ok(Some(mut s)) => {
                s.line = k + 1;
                log.scans.push(s);
            }
            Ok(None) => log.ignored_lines += 1,
            Err(reason) => log.skipped.push(SkippedLine {
                line: k + 1,
                reason,
            }),
        }
    }
    log
}

/// Parses one line: `Ok(None)` for a line that is not a laser message.
pub fn parse_line(line: &str) -> Result<Option<CarmenScan>, CarmenLineError> {
    let mut tokens = line.split_ascii_whitespace();
    match tokens.next() {
        Some("FLASER") => parse_flaser(&mut Fields(tokens)).map(Some),
        Some("ROBOTLASER1") => parse_robotlaser1(&mut Fields(tokens)).map(Some),
        _ => Ok(None),
    }
}

struct Fields<'a, I: Iterator<Item = &'a str>>(I);

impl<'a, I: Iterator<Item = &'a str>> Fields<'a, I> {
    fn text(&mut self, field: &'static str) -> Result<&'a str, CarmenLineError> {
        self.0.next().ok_or(CarmenLineError::Missing(field))
    }

    fn number(&mut self, field: &'static str) -> Result<f64, CarmenLineError> {
        let t = self.text(field)?;
        match t.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(bad(field, t)),
        }
    }

    fn count(&mut self, field: &'static str) -> Result<usize, CarmenLineError> {
        let t = self.text(field)?;
        t.parse::<usize>().map_err(|_| bad(field, t))
    }

    fn ranges(&mut self, n: usize) -> Result<Vec<f32>, CarmenLineError> {
        let mut r = Vec::with_capacity(n);
        for _ in 0..n {
            let t = self.text("range")?;
            // NaN and infinite ranges are readings preprocessing knows how to handle.
            r.push(t.parse::<f32>().map_err(|_| bad("range", t))?);
        }
        Ok(r)
    }

    fn rest(&mut self) -> usize {
        self.0.by_ref().count()
    }
}

fn bad(field: &'static str, text: &str) -> CarmenLineError {
    CarmenLineError::BadNumber {
        field,
        text: text.chars().take(32).collect(),
    }
}

/// The angular step of an `n`-beam FLASER scan over 180°.
pub fn flaser_increment_rad(n: usize) -> f64 {
    let steps = if n % 2 == 1 { n - 1 } else { n };
    std::f64::consts::PI / steps.max(1) as f64
}

fn parse_flaser<'a>(
    f: &mut Fields<'a, impl Iterator<Item = &'a str>>,
) -> Result<CarmenScan, CarmenLineError> {
    let n = f.count("n")?;
    if n == 0 {
        return Err(CarmenLineError::BeamCount {
            declared: 0,
            found: 0,
        });
    }
    // After the ranges: 6 pose numbers, timestamp, host, logger timestamp.
    let fields: Vec<&str> = f.0.by_ref().collect();
    if fields.len() != n + 9 {
        return Err(CarmenLineError::BeamCount {
            declared: n,
            found: fields.len().saturating_sub(9),
        });
    }
    let mut f = Fields(fields.into_iter());
    let ranges = f.ranges(n)?;
    let x = f.number("x")?;
    let y = f.number("y")?;
    let theta = f.number("theta")?;
    for name in ["odom_x", "odom_y", "odom_theta"] {
        f.number(name)?;
    }
    let stamp_s = f.number("ipc_timestamp")?;
    Ok(CarmenScan {
        scan: Scan2 {
            angle_min_rad: -std::f64::consts::FRAC_PI_2,
            angle_increment_rad: flaser_increment_rad(n),
            ranges_m: ranges,
        },
        world_from_laser: pose2(x, y, theta),
        stamp_s,
        line: 0,
    })
}

fn parse_robotlaser1<'a>(
    f: &mut Fields<'a, impl Iterator<Item = &'a str>>,
) -> Result<CarmenScan, CarmenLineError> {
    f.text("laser_type")?;
    let start = f.number("start_angle")?;
    f.number("field_of_view")?;
    let res = f.number("angular_resolution")?;
    for name in ["maximum_range", "accuracy", "remission_mode"] {
        f.number(name)?;
    }
    let n = f.count("num_readings")?;
    let ranges = f.ranges(n)?;
    let m = f.count("num_remissions")?;
    for _ in 0..m {
        f.text("remission")?;
    }
    let x = f.number("laser_x")?;
    let y = f.number("laser_y")?;
    let theta = f.number("laser_theta")?;
    for name in [
        "robot_x",
        "robot_y",
        "robot_theta",
        "laser_tv",
        "laser_rv",
        "forward_safety_dist",
        "side_safety_dist",
        "turn_axis",
    ] {
        f.number(name)?;
    }
    let stamp_s = f.number("ipc_timestamp")?;
    f.text("hostname")?;
    f.number("logger_timestamp")?;
    let extra = f.rest();
    if extra > 0 {
        return Err(CarmenLineError::BeamCount {
            declared: n,
            found: n + extra,
        });
    }
    Ok(CarmenScan {
        scan: Scan2 {
            angle_min_rad: start,
            angle_increment_rad: res,
            ranges_m: ranges,
        },
        world_from_laser: pose2(x, y, theta),
        stamp_s,
        line: 0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flaser(n: usize, ranges: &str, pose: &str) -> String {
        format!("FLASER {n} {ranges} {pose} 0 0 0 21.0199 pippo 21.0199")
    }

    #[test]
    fn parses_flaser_with_step_from_beam_count() {
        let r180 = vec!["1.5"; 180].join(" ");
        let line = flaser(180, &r180, "0.89706 -0.180771 -0.454003");
        let s = parse_line(&line).unwrap().unwrap();
        assert_eq!(s.scan.ranges_m.len(), 180);
        assert!((s.scan.angle_increment_rad.to_degrees() - 1.0).abs() < 1e-12);
        assert!((s.scan.angle_min_rad.to_degrees() + 90.0).abs() < 1e-12);
        assert!((s.world_from_laser.translation.x - 0.89706).abs() < 1e-12);
        assert!((s.stamp_s - 21.0199).abs() < 1e-12);
        for (n, deg) in [(181, 1.0), (360, 0.5), (361, 0.5)] {
            assert!((flaser_increment_rad(n).to_degrees() - deg).abs() < 1e-12);
        }
        // 181 beams end at +90°.
        let s = Scan2 {
            angle_min_rad: -std::f64::consts::FRAC_PI_2,
            angle_increment_rad: flaser_increment_rad(181),
            ranges_m: vec![1.0; 181],
        };
        assert!((s.angle_rad(180).to_degrees() - 90.0).abs() < 1e-9);
    }

    #[test]
    fn corrupt_lines_are_skipped_and_counted() {
        let good = flaser(3, "1 2 3", "0 0 0");
        let text = [
            "# comment",
            "PARAM robot_width 0.5",
            good.as_str(),
            "FLASER",                               // no beam count
            "FLASER 3 1 2",                         // short
            "FLASER 3 1 2 3 0 0 0 0 0 0 1.0 host",  // truncated tail
            "FLASER 4 1 2 3 0 0 0 0 0 0 1 host 1",  // wrong beam count
            "FLASER x 1 2 3 0 0 0 0 0 0 1 host 1",  // garbage count
            "FLASER 3 1 2 3 nan 0 0 0 0 0 1 h 1",   // NaN pose
            "FLASER 3 1 zz 3 0 0 0 0 0 0 1 h 1",    // garbage range
            "FLASER 3 1 nan inf 0 0 0 0 0 0 2 h 2", // NaN/inf ranges are fine
            "\u{fffd}\u{fffd} garbage \0",
            "",
            good.as_str(),
        ]
        .join("\n");
        let log = parse_log(&text);
        assert_eq!(log.scans.len(), 3);
        assert_eq!(log.skipped.len(), 7, "{:?}", log.skipped);
        assert_eq!(log.ignored_lines, 4);
        assert_eq!(log.scans[0].line, 3);
        assert!(log.scans[1].scan.ranges_m[1].is_nan());
        assert!(matches!(
            log.skipped[3].reason,
            CarmenLineError::BeamCount {
                declared: 4,
                found: 3
            }
        ));
        assert!(matches!(
            log.skipped[5].reason,
            CarmenLineError::BadNumber { field: "x", .. }
        ));
    }

    #[test]
    fn parses_robotlaser1() {
        let line = "ROBOTLASER1 0 -1.5 3.0 0.0174533 81.9 0.01 0 3 1.0 2.0 3.0 0 \
                    1.0 2.0 0.5 0.9 2.0 0.5 0 0 0.2 0.2 0 100.5 host 100.6";
        let s = parse_line(line).unwrap().unwrap();
        assert_eq!(s.scan.ranges_m, vec![1.0, 2.0, 3.0]);
        assert!((s.scan.angle_min_rad + 1.5).abs() < 1e-12);
        assert!((s.world_from_laser.translation.x - 1.0).abs() < 1e-12);
        assert!((s.stamp_s - 100.5).abs() < 1e-12);
        assert!(parse_line("ROBOTLASER1 0 -1.5 3.1 0.01 80 0.01 0 3 1 2").is_err());
        assert!(parse_line(&format!("{line} extra")).is_err());
    }
}
