//! Timestamped floor trajectories: means of poses (circular mean of heading), the
//! paper's moving average, and interpolation that refuses to bridge gaps.

use nalgebra::{Matrix3, Vector2};

use crate::angle;
use crate::pose::{Pose2, heading, pose2};

/// The mean of floor poses: mean translation, circular mean of heading
/// (`atan2(Σ sin θ, Σ cos θ)`). `None` for no poses.
pub fn mean_pose(poses: &[Pose2]) -> Option<Pose2> {
    if poses.is_empty() {
        return None;
    }
    let n = poses.len() as f64;
    let t = poses
        .iter()
        .fold(Vector2::zeros(), |acc, p| acc + p.translation.vector)
        / n;
    let (s, c) = poses.iter().fold((0.0, 0.0), |(s, c), p| {
        let (ps, pc) = heading(p).sin_cos();
        (s + ps, c + pc)
    });
    Some(pose2(t.x, t.y, s.atan2(c)))
}

/// The sample covariance of poses about their mean (`(x, y, θ)` with heading
/// differences through [`angle::difference`]), divided by `n − 1`. Zero for fewer than
/// two poses.
pub fn pose_covariance(poses: &[Pose2], mean: &Pose2) -> Matrix3<f64> {
    if poses.len() < 2 {
        return Matrix3::zeros();
    }
    let mut cov = Matrix3::zeros();
    for p in poses {
        let d = nalgebra::Vector3::new(
            p.translation.x - mean.translation.x,
            p.translation.y - mean.translation.y,
            angle::difference(heading(p), heading(mean)),
        );
        cov += d * d.transpose();
    }
    cov / (poses.len() - 1) as f64
}

/// The pose at time `t_s` by linear interpolation of translation and heading (the short
/// way round) between the two samples around it.
///
/// `None` when `t_s` is outside the trajectory or the two samples around it are more
/// than `max_gap_s` apart: a laser scan without a fresh pose must be skipped, never
/// mapped with a stale one. A sample exactly at `t_s` is returned as is. The trajectory
/// must be sorted by time.
pub fn pose_at(trajectory: &[(f64, Pose2)], t_s: f64, max_gap_s: f64) -> Option<Pose2> {
    let after = trajectory.partition_point(|(t, _)| *t < t_s);
    let (t1, p1) = trajectory.get(after)?;
    if *t1 == t_s {
        return Some(*p1);
    }
    let (t0, p0) = trajectory.get(after.checked_sub(1)?)?;
    let span = t1 - t0;
    if span > max_gap_s || span <= 0.0 {
        return None;
    }
    let s = (t_s - t0) / span;
    let t = p0.translation.vector.lerp(&p1.translation.vector, s);
    let th = heading(p0) + s * angle::difference(heading(p1), heading(p0));
    Some(pose2(t.x, t.y, th))
}

/// The paper's simple moving average of a trajectory: each sample becomes the mean
/// ([`mean_pose`]) of the `window` samples centred on it, shrunk near the ends of its
/// run. A run ends where the localizing cuboid changes (`tracked[i] != tracked[i + 1]`,
/// i.e. at a transition) or where two samples are more than `max_gap_s` apart: the
/// average never crosses either. `tracked` is parallel to `trajectory`; samples
/// beyond its length count as one more run. A `window` of 0 or 1 returns the input.
pub fn moving_average(
    trajectory: &[(f64, Pose2)],
    tracked: &[u32],
    window: usize,
    max_gap_s: f64,
) -> Vec<(f64, Pose2)> {
    let half = window.saturating_sub(1) / 2;
    let n = trajectory.len();
    // Start index of the run each sample belongs to, and end (exclusive).
    let mut run_start = vec![0; n];
    for i in 1..n {
        let split = tracked.get(i) != tracked.get(i - 1)
            || trajectory[i].0 - trajectory[i - 1].0 > max_gap_s;
        run_start[i] = if split { i } else { run_start[i - 1] };
    }
    let mut run_end = vec![n; n];
    for i in (0..n.saturating_sub(1)).rev() {
        run_end[i] = if run_start[i + 1] == run_start[i] {
            run_end[i + 1]
        } else {
            i + 1
        };
    }
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        // Symmetric window, shrunk so it stays inside the run.
        let h = half.min(i - run_start[i]).min(run_end[i] - 1 - i);
        let poses: Vec<Pose2> = trajectory[i - h..=i + h].iter().map(|(_, p)| *p).collect();
        let p = mean_pose(&poses).unwrap_or(trajectory[i].1);
        out.push((trajectory[i].0, p));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn pose_at_interpolates_and_refuses_gaps() {
        let traj = vec![
            (0.0, pose2(0.0, 0.0, 0.0)),
            (0.2, pose2(0.2, 0.0, 0.0)),
            (2.0, pose2(2.0, 0.0, 0.0)),
        ];
        let p = pose_at(&traj, 0.1, 0.5).unwrap();
        assert!((p.translation.x - 0.1).abs() < 1e-12);
        assert_eq!(pose_at(&traj, 0.2, 0.5), Some(traj[1].1));
        assert_eq!(pose_at(&traj, 1.0, 0.5), None, "1.8 s gap");
        assert!(pose_at(&traj, 1.0, 2.0).is_some());
        assert_eq!(pose_at(&traj, -0.1, 0.5), None);
        assert_eq!(pose_at(&traj, 2.1, 0.5), None);
        assert_eq!(pose_at(&[], 0.0, 0.5), None);
    }

    #[test]
    fn heading_interpolation_wraps_across_pi() {
        let traj = vec![
            (0.0, pose2(0.0, 0.0, PI - 0.1)),
            (1.0, pose2(0.0, 0.0, -PI + 0.1)),
        ];
        let p = pose_at(&traj, 0.5, 2.0).unwrap();
        assert!(
            angle::difference(heading(&p), PI).abs() < 1e-12,
            "{}",
            heading(&p)
        );
        let p = pose_at(&traj, 0.25, 2.0).unwrap();
        assert!(angle::difference(heading(&p), PI - 0.05).abs() < 1e-12);
    }

    #[test]
    fn circular_mean_of_headings_near_pi() {
        let m = mean_pose(&[pose2(0.0, 0.0, PI - 0.2), pose2(2.0, 0.0, -PI + 0.1)]).unwrap();
        assert!(angle::difference(heading(&m), PI - 0.05).abs() < 1e-12);
        assert!((m.translation.x - 1.0).abs() < 1e-12);
        assert_eq!(mean_pose(&[]), None);
    }

    #[test]
    fn moving_average_stops_at_runs() {
        let traj: Vec<(f64, Pose2)> = (0..8)
            .map(|i| {
                let t = if i < 6 {
                    i as f64 * 0.1
                } else {
                    5.0 + i as f64 * 0.1
                };
                (t, pose2(i as f64, 0.0, 0.0))
            })
            .collect();
        let tracked = [1, 1, 1, 2, 2, 2, 2, 2];
        let s = moving_average(&traj, &tracked, 3, 0.5);
        let x: Vec<f64> = s.iter().map(|(_, p)| p.translation.x).collect();
        // Runs: [0, 1, 2] (cuboid 1), [3, 4, 5] (cuboid 2), [6, 7] (after the gap).
        let expected = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0];
        for (a, b) in x.iter().zip(expected) {
            assert!((a - b).abs() < 1e-12, "{x:?}");
        }
        // Noise is averaged inside a run.
        let noisy: Vec<(f64, Pose2)> = (0..5)
            .map(|i| {
                (
                    i as f64 * 0.1,
                    pose2(if i % 2 == 0 { 0.1 } else { -0.1 }, 0.0, 0.0),
                )
            })
            .collect();
        let s = moving_average(&noisy, &[7; 5], 3, 0.5);
        assert!((s[2].1.translation.x - (-0.1 / 3.0)).abs() < 1e-12);
    }
}
