//! The conformance suite every [`Laser`] backend must pass (public with the `testing`
//! feature, so that a laser in another crate runs the same checks).

#![cfg(any(test, feature = "testing"))]

use super::{Laser, LaserScan};

/// Takes `n` scans from `l` and checks the contract of [`Laser`]: a name, scans that
/// agree with [`Laser::info`] (beam count, angles, range limits), every range NaN,
/// INFINITY or within the limits, and stamps that never decrease. Returns the scans.
///
/// Panics (it is a test) with a message naming what broke the contract.
pub fn laser_conformance(l: &mut dyn Laser, n: usize) -> Vec<LaserScan> {
    assert!(!l.name().is_empty(), "a laser needs a name");
    let info = l.info().clone();
    assert!(
        info.range_min_m > 0.0 && info.range_max_m > info.range_min_m,
        "range limits {} … {} m",
        info.range_min_m,
        info.range_max_m
    );
    let mut scans = Vec::new();
    let mut last = f64::NEG_INFINITY;
    for i in 0..n {
        let s = l
            .scan()
            .unwrap_or_else(|e| panic!("scan {i} of {} failed: {e}", l.name()));
        assert_eq!(s.ranges_m.len(), info.beam_count, "scan {i}: beam count");
        assert!(
            (s.angle_min_rad - info.angle_min_rad).abs() < 1e-9,
            "scan {i}: first angle"
        );
        assert!(
            (s.angle_increment_rad - info.angle_increment_rad).abs() < 1e-9,
            "scan {i}: angle increment"
        );
        assert!(s.angle_increment_rad > 0.0, "beams must run right to left");
        assert_eq!(s.range_min_m, info.range_min_m, "scan {i}: range_min_m");
        assert_eq!(s.range_max_m, info.range_max_m, "scan {i}: range_max_m");
        for &r in &s.ranges_m {
            assert!(
                r.is_nan() || r == f32::INFINITY || (s.range_min_m..=s.range_max_m).contains(&r),
                "scan {i}: range {r}"
            );
        }
        assert!(
            s.stamp_s.is_finite() && s.stamp_s >= last,
            "scan {i}: stamp {} after {last}",
            s.stamp_s
        );
        last = s.stamp_s;
        scans.push(s);
    }
    scans
}
