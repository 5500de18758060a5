//! The one place where angles are normalised.

use std::f64::consts::{PI, TAU};

/// Normalises an angle in radians to the half-open interval `(-π, π]`.
///
/// Every angle difference in waymark goes through this function, so that "turn left by
/// 350°" never reaches a user: it becomes "turn right by 10°".
pub fn normalize(angle_rad: f64) -> f64 {
    if !angle_rad.is_finite() {
        return angle_rad;
    }
    let mut a = angle_rad.rem_euclid(TAU); // [0, 2π)
    if a > PI {
        a -= TAU;
    }
    a
}

/// Signed smallest difference `to - from`, normalised to `(-π, π]`.
pub fn difference(to_rad: f64, from_rad: f64) -> f64 {
    normalize(to_rad - from_rad)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn known_values() {
        assert!((normalize(3.0 * PI) - PI).abs() < 1e-12);
        assert!((normalize(-PI) - PI).abs() < 1e-12);
        assert!((normalize(TAU + 0.25) - 0.25).abs() < 1e-12);
        assert!((difference(0.1, TAU - 0.1) - 0.2).abs() < 1e-12);
    }

    proptest! {
        #[test]
        fn in_range_and_equivalent(a in -1e4f64..1e4) {
            let n = normalize(a);
            prop_assert!(n > -PI - 1e-12 && n <= PI + 1e-12);
            let k = (a - n) / TAU;
            prop_assert!((k - k.round()).abs() < 1e-6);
        }
    }
}
