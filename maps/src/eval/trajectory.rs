//! Trajectories (time-stamped floor poses), their CSV form, and the absolute trajectory
//! error (ATE) of Sturm et al. (2012).

use std::path::Path;

use nalgebra::Point2;

use super::EvalError;
use super::icp::rigid_fit;
use crate::pose::{Pose2, heading, pose2, position};

/// The header line of a trajectory CSV file.
pub const TRAJECTORY_CSV_HEADER: &str = "t_s,x_m,y_m,theta_rad";

/// A floor pose at a time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StampedPose {
    /// Time stamp, seconds (any epoch, shared by the trajectories compared).
    pub t_s: f64,
    /// The pose (`world_from_base`).
    pub pose: Pose2,
}

/// Parses a trajectory CSV: the header [`TRAJECTORY_CSV_HEADER`], then one
/// `t_s,x_m,y_m,theta_rad` row per pose with strictly increasing stamps. Blank lines and
/// lines starting with `#` are ignored. Errors give the 1-based line number.
pub fn parse_trajectory_csv(text: &str) -> Result<Vec<StampedPose>, EvalError> {
    let bad = |line: usize, problem: String| EvalError::Csv { line, problem };
    let mut rows = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
    match rows.next() {
        None => {
            return Err(bad(
                1,
                format!("empty file (expected `{TRAJECTORY_CSV_HEADER}`)"),
            ));
        }
        Some((n, l)) if l.replace(' ', "") != TRAJECTORY_CSV_HEADER => {
            return Err(bad(
                n,
                format!("expected the header `{TRAJECTORY_CSV_HEADER}`, found `{l}`"),
            ));
        }
        Some(_) => {}
    }
    let mut out: Vec<StampedPose> = Vec::new();
    for (n, l) in rows {
        let fields: Vec<&str> = l.split(',').map(str::trim).collect();
        if fields.len() != 4 {
            return Err(bad(n, format!("expected 4 fields, found {}", fields.len())));
        }
        let mut v = [0.0; 4];
        for (k, (f, name)) in fields
            .iter()
            .zip(["t_s", "x_m", "y_m", "theta_rad"])
            .enumerate()
        {
            v[k] = f
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| bad(n, format!("{name} `{f}` is not a finite number")))?;
        }
        if let Some(prev) = out.last()
            && v[0] <= prev.t_s
        {
            return Err(bad(
                n,
                format!("time stamps must increase ({} after {})", v[0], prev.t_s),
            ));
        }
        out.push(StampedPose {
            t_s: v[0],
            pose: pose2(v[1], v[2], v[3]),
        });
    }
    Ok(out)
}

/// The CSV text of a trajectory (header, then one row per pose; numbers in Rust's
/// shortest round-trip form, so [`parse_trajectory_csv`] gives back the same values).
pub fn format_trajectory_csv(trajectory: &[StampedPose]) -> String {
    let mut s = String::with_capacity(32 * (trajectory.len() + 1));
    s.push_str(TRAJECTORY_CSV_HEADER);
    s.push('\n');
    for p in trajectory {
        let (x, y) = (p.pose.translation.x, p.pose.translation.y);
        s.push_str(&format!("{},{x},{y},{}\n", p.t_s, heading(&p.pose)));
    }
    s
}

/// Reads a trajectory CSV file ([`parse_trajectory_csv`]).
pub fn read_trajectory_csv(path: &Path) -> Result<Vec<StampedPose>, EvalError> {
    let text = std::fs::read_to_string(path).map_err(|source| EvalError::Io {
        action: "cannot read",
        path: path.to_path_buf(),
        source,
    })?;
    parse_trajectory_csv(&text)
}

/// Writes a trajectory CSV file ([`format_trajectory_csv`]) atomically: a temporary file
/// beside it, then a rename.
pub fn write_trajectory_csv(path: &Path, trajectory: &[StampedPose]) -> Result<(), EvalError> {
    let tmp = path.with_extension("csv.tmp");
    let result = std::fs::write(&tmp, format_trajectory_csv(trajectory))
        .and_then(|()| std::fs::rename(&tmp, path));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(|source| EvalError::Io {
        action: "cannot write",
        path: path.to_path_buf(),
        source,
    })
}

/// Associated positions `(estimate, truth)`, and how many estimates were skipped.
pub type Association = (Vec<(Point2<f64>, Point2<f64>)>, usize);

/// Pairs of positions `(estimate, truth)`: the truth is interpolated linearly at each
/// estimate stamp; estimates outside the truth's time span are skipped (their number
/// is returned second). The truth need not be sorted.
pub fn associate(estimate: &[StampedPose], truth: &[StampedPose]) -> Association {
    let mut truth: Vec<StampedPose> = truth
        .iter()
        .filter(|p| p.t_s.is_finite())
        .copied()
        .collect();
    truth.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    let mut pairs = Vec::with_capacity(estimate.len());
    let mut skipped = 0;
    for e in estimate {
        let i = truth.partition_point(|p| p.t_s <= e.t_s);
        let at = if i == 0 {
            None
        } else if i == truth.len() {
            (truth[i - 1].t_s == e.t_s).then(|| position(&truth[i - 1].pose))
        } else {
            let (a, b) = (&truth[i - 1], &truth[i]);
            let f = (e.t_s - a.t_s) / (b.t_s - a.t_s);
            let (pa, pb) = (position(&a.pose), position(&b.pose));
            Some(pa + (pb - pa) * f)
        };
        match at {
            Some(q) => pairs.push((position(&e.pose), q)),
            None => skipped += 1,
        }
    }
    (pairs, skipped)
}

/// The absolute trajectory error.
#[derive(Clone, Debug, PartialEq)]
pub struct Ate {
    /// The alignment used: an estimated position `p` is compared with the truth at
    /// `truth_from_estimate * p`.
    pub truth_from_estimate: Pose2,
    /// Associated pose pairs.
    pub pairs: usize,
    /// Estimated poses outside the truth's time span (not compared).
    pub skipped: usize,
    /// Root mean square of the position errors, metres: **the ATE**.
    pub rmse_m: f64,
    /// Mean position error, metres.
    pub mean_m: f64,
    /// Largest position error, metres.
    pub max_m: f64,
}

/// The ATE with the estimate aligned to the truth by its own least-squares rigid
/// transform (Umeyama without scale on the associated positions): the standard
/// definition of Sturm et al. (2012) and the headline number of `waymark eval`.
pub fn ate(estimate: &[StampedPose], truth: &[StampedPose]) -> Result<Ate, EvalError> {
    let (pairs, skipped) = associate(estimate, truth);
    let Some(truth_from_estimate) = rigid_fit(&pairs) else {
        return Err(empty_association(estimate, truth));
    };
    Ok(errors(&pairs, skipped, truth_from_estimate))
}

/// The ATE with a given alignment, e.g. the map's ICP transform `truth_from_built`
/// when the estimate lives in the built map's frame. It is at least [`ate`]'s value.
pub fn ate_with_alignment(
    estimate: &[StampedPose],
    truth: &[StampedPose],
    truth_from_estimate: &Pose2,
) -> Result<Ate, EvalError> {
    let (pairs, skipped) = associate(estimate, truth);
    if pairs.is_empty() {
        return Err(empty_association(estimate, truth));
    }
    Ok(errors(&pairs, skipped, *truth_from_estimate))
}

fn errors(pairs: &[(Point2<f64>, Point2<f64>)], skipped: usize, t: Pose2) -> Ate {
    let d: Vec<f64> = pairs.iter().map(|(e, q)| (t * e - q).norm()).collect();
    let n = d.len().max(1) as f64;
    Ate {
        truth_from_estimate: t,
        pairs: d.len(),
        skipped,
        rmse_m: (d.iter().map(|x| x * x).sum::<f64>() / n).sqrt(),
        mean_m: d.iter().sum::<f64>() / n,
        max_m: d.iter().copied().fold(0.0, f64::max),
    }
}

fn span(t: &[StampedPose]) -> (f64, f64) {
    t.iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.t_s), b.max(p.t_s))
        })
}

fn empty_association(estimate: &[StampedPose], truth: &[StampedPose]) -> EvalError {
    let (e0, e1) = span(estimate);
    let (t0, t1) = span(truth);
    EvalError::EmptyAssociation {
        estimate_poses: estimate.len(),
        truth_poses: truth.len(),
        estimate_span_s: [e0, e1],
        truth_span_s: [t0, t1],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn walk(n: usize) -> Vec<StampedPose> {
        (0..n)
            .map(|k| {
                let t = k as f64 * 0.1;
                StampedPose {
                    t_s: t,
                    pose: pose2(
                        3.0 * (0.2 * t).cos() + 0.1 * t,
                        2.0 * (0.3 * t).sin(),
                        0.2 * t,
                    ),
                }
            })
            .collect()
    }

    fn moved(traj: &[StampedPose], by: &Pose2) -> Vec<StampedPose> {
        traj.iter()
            .map(|p| StampedPose {
                t_s: p.t_s,
                pose: by * p.pose,
            })
            .collect()
    }

    #[test]
    fn ate_against_itself_moved_is_zero() {
        let truth = walk(500);
        let est_from_truth = pose2(5.0, -2.0, 2.0);
        let est = moved(&truth, &est_from_truth);
        let a = ate(&est, &truth).unwrap();
        assert!(a.rmse_m < 1e-9 && a.max_m < 1e-9, "{a:?}");
        assert_eq!((a.pairs, a.skipped), (500, 0));
        // Aligned by the known inverse it is zero too; by the identity it is not.
        let known = ate_with_alignment(&est, &truth, &est_from_truth.inverse()).unwrap();
        assert!(known.rmse_m < 1e-9);
        assert!(
            ate_with_alignment(&est, &truth, &Pose2::identity())
                .unwrap()
                .rmse_m
                > 1.0
        );
    }

    #[test]
    fn ate_with_noise_of_known_sigma() {
        let truth = walk(4000);
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let sigma = 0.05;
        let mut gauss = || {
            // Box–Muller.
            let (u1, u2): (f64, f64) = (rng.random_range(1e-12..1.0), rng.random());
            (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos() * sigma
        };
        let est: Vec<_> = moved(&truth, &pose2(1.0, 2.0, -0.5))
            .into_iter()
            .map(|mut p| {
                p.pose.translation.vector.x += gauss();
                p.pose.translation.vector.y += gauss();
                p
            })
            .collect();
        let a = ate(&est, &truth).unwrap();
        // Two axes of σ each: the RMSE of the 2-D error is σ√2.
        let expected = sigma * 2f64.sqrt();
        assert!(
            (a.rmse_m / expected - 1.0).abs() < 0.05,
            "{} vs {expected}",
            a.rmse_m
        );
    }

    #[test]
    fn truth_is_interpolated_and_outside_stamps_skipped() {
        let truth = vec![
            StampedPose {
                t_s: 0.0,
                pose: pose2(0.0, 0.0, 0.0),
            },
            StampedPose {
                t_s: 2.0,
                pose: pose2(2.0, 0.0, 0.0),
            },
        ];
        let est = vec![
            StampedPose {
                t_s: -1.0,
                pose: pose2(9.0, 9.0, 0.0),
            },
            StampedPose {
                t_s: 0.5,
                pose: pose2(0.5, 0.0, 0.0),
            },
            StampedPose {
                t_s: 2.0,
                pose: pose2(2.0, 0.0, 0.0),
            },
            StampedPose {
                t_s: 3.0,
                pose: pose2(9.0, 9.0, 0.0),
            },
        ];
        let (pairs, skipped) = associate(&est, &truth);
        assert_eq!((pairs.len(), skipped), (2, 2));
        assert!((pairs[0].1 - Point2::new(0.5, 0.0)).norm() < 1e-12);
        let late: Vec<_> = est
            .iter()
            .map(|p| StampedPose {
                t_s: p.t_s + 100.0,
                ..*p
            })
            .collect();
        let e = ate(&late, &truth).unwrap_err();
        assert!(matches!(e, EvalError::EmptyAssociation { .. }), "{e}");
        assert!(e.to_string().contains("time span"), "{e}");
    }

    #[test]
    fn csv_round_trip() {
        let t = walk(50);
        let text = format_trajectory_csv(&t);
        assert!(text.starts_with("t_s,x_m,y_m,theta_rad\n"));
        let back = parse_trajectory_csv(&text).unwrap();
        assert_eq!(back.len(), t.len());
        for (a, b) in back.iter().zip(&t) {
            assert_eq!(a.t_s, b.t_s);
            assert_eq!(a.pose.translation, b.pose.translation);
            assert!((heading(&a.pose) - heading(&b.pose)).abs() < 1e-15);
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("trajectory.csv");
        write_trajectory_csv(&path, &t).unwrap();
        assert_eq!(read_trajectory_csv(&path).unwrap(), back);
        let e = read_trajectory_csv(&dir.path().join("absent.csv")).unwrap_err();
        assert!(e.to_string().contains("absent.csv"), "{e}");
    }

    #[test]
    fn malformed_csv_names_the_line_and_the_problem() {
        let cases = [
            ("", 1, "empty"),
            ("t,x,y\n", 1, "header"),
            ("t_s,x_m,y_m,theta_rad\n0,1,2,3\n1,2,3\n", 3, "4 fields"),
            ("t_s,x_m,y_m,theta_rad\n\n# c\n0,1,abc,3\n", 4, "y_m `abc`"),
            ("t_s,x_m,y_m,theta_rad\n0,1,2,NaN\n", 2, "theta_rad"),
            ("t_s,x_m,y_m,theta_rad\n1,0,0,0\n1,0,0,0\n", 3, "increase"),
        ];
        for (text, line, what) in cases {
            match parse_trajectory_csv(text) {
                Err(e @ EvalError::Csv { line: l, .. }) => {
                    assert_eq!(l, line, "{text:?}: {e}");
                    assert!(e.to_string().contains(what), "{text:?}: {e}");
                }
                other => panic!("{text:?}: {other:?}"),
            }
        }
        assert_eq!(
            parse_trajectory_csv("t_s,x_m,y_m,theta_rad\n").unwrap(),
            vec![]
        );
    }
}
