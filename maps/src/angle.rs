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

/// Serde for an angle kept in radians inside and written in degrees in configuration
/// files (`#[serde(rename = "x_deg", with = "waymark_maps::angle::degrees")]`): the one
/// conversion at the edge.
pub mod degrees {
    use serde::{Deserialize, Deserializer, Serializer};

    /// Writes radians as degrees.
    pub fn serialize<S: Serializer>(rad: &f64, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_f64(round_degrees(rad.to_degrees()))
    }

    /// Reads degrees as radians.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        f64::deserialize(d).map(f64::to_radians)
    }

    /// Degrees without the noise of the round trip through radians (`45.00000000000001`).
    fn round_degrees(deg: f64) -> f64 {
        let r = (deg * 1e9).round() / 1e9;
        if r.is_finite() { r } else { deg }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn degrees_in_files_radians_inside() {
        #[derive(serde::Serialize, serde::Deserialize)]
        struct S {
            #[serde(rename = "turn_deg", with = "super::degrees")]
            turn_rad: f64,
        }
        let s: S = serde_json::from_str(r#"{"turn_deg": 45}"#).unwrap();
        assert!((s.turn_rad - PI / 4.0).abs() < 1e-15);
        assert_eq!(serde_json::to_string(&s).unwrap(), r#"{"turn_deg":45.0}"#);
    }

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
