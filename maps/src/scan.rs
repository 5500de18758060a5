//! A planar laser scan and its preprocessing as the paper does it.
//!
//! [`Scan2`] is the pure scan of this crate: beams ordered right to left (anticlockwise),
//! beam `i` at angle `angle_min_rad + i · angle_increment_rad` in the laser frame (x
//! forward, y left). A device driver's own scan type converts to it.
//!
//! [`preprocess`] applies the paper's steps: ranges beyond the clip (3.5 m by default)
//! become "no hit" beams that are free up to the clip, infinities are dropped, and NaNs
//! are interpolated linearly from the nearest valid neighbours on both sides (a NaN with
//! a valid neighbour on one side only is dropped). A scan with no valid beam at all is an
//! error.

use serde::{Deserialize, Serialize};

/// A planar laser scan, beams right to left (anticlockwise).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scan2 {
    /// Angle of the first beam in the laser frame, radians.
    pub angle_min_rad: f64,
    /// Angle between consecutive beams, radians (positive: anticlockwise).
    pub angle_increment_rad: f64,
    /// One range per beam, metres (NaN: no reading, +∞: no return).
    pub ranges_m: Vec<f32>,
}

impl Scan2 {
    /// The angle of beam `i` in the laser frame, radians.
    pub fn angle_rad(&self, i: usize) -> f64 {
        self.angle_min_rad + i as f64 * self.angle_increment_rad
    }
}

/// Preprocessing parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PreprocessConfig {
    /// Ranges beyond this are "no hit": the beam is free up to the clip. The paper: 3.5 m.
    pub clip_m: f32,
    /// Ranges below this are invalid readings (dropped, and not used to interpolate).
    pub min_range_m: f32,
}

impl Default for PreprocessConfig {
    fn default() -> Self {
        Self {
            clip_m: 3.5,
            min_range_m: 0.02,
        }
    }
}

/// One preprocessed beam.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Beam {
    /// Angle in the laser frame, radians.
    pub angle_rad: f64,
    /// Range, metres, at most the clip.
    pub range_m: f32,
    /// True when the beam ends on an obstacle; false when it is free up to `range_m`.
    pub hit: bool,
}

/// The preprocessed beams of one scan and what was done to them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Preprocessed {
    /// The usable beams, right to left.
    pub beams: Vec<Beam>,
    /// NaN beams filled by linear interpolation.
    pub interpolated: usize,
    /// Beams dropped (infinite, too short, or NaN without valid neighbours on both sides).
    pub dropped: usize,
    /// Beams clipped to "no hit".
    pub clipped: usize,
}

/// Why a scan cannot be used.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ScanError {
    /// The scan has no beam with a valid reading (e.g. all NaN).
    #[error("the scan has no valid beam ({beams} beams, all NaN, infinite or too short)")]
    NoValidBeams {
        /// Number of beams of the scan.
        beams: usize,
    },
    /// The scan's geometry or the configuration is not finite or not positive.
    #[error("invalid scan geometry or preprocessing configuration: {0}")]
    Invalid(String),
}

fn is_valid(r: f32, cfg: &PreprocessConfig) -> bool {
    r.is_finite() && r >= cfg.min_range_m
}

/// Preprocesses a scan as the paper does (see the module docs).
pub fn preprocess(scan: &Scan2, cfg: &PreprocessConfig) -> Result<Preprocessed, ScanError> {
    if !(scan.angle_min_rad.is_finite() && scan.angle_increment_rad.is_finite()) {
        return Err(ScanError::Invalid("angles must be finite".into()));
    }
    if !(cfg.clip_m.is_finite() && cfg.clip_m > 0.0 && cfg.min_range_m.is_finite()) {
        return Err(ScanError::Invalid(format!(
            "clip {} m / min range {} m",
            cfg.clip_m, cfg.min_range_m
        )));
    }
    let r = &scan.ranges_m;
    let mut out = Preprocessed {
        beams: Vec::with_capacity(r.len()),
        ..Preprocessed::default()
    };
    // Index of the previous valid beam, for interpolating NaN runs.
    let mut prev_valid: Option<usize> = None;
    let mut i = 0;
    while i < r.len() {
        let v = r[i];
        if v.is_nan() {
            // The NaN run [i, j).
            let mut j = i;
            while j < r.len() && r[j].is_nan() {
                j += 1;
            }
            let next_valid = (j < r.len() && is_valid(r[j], cfg)).then_some(j);
            match (prev_valid, next_valid) {
                (Some(a), Some(b)) if a + 1 == i => {
                    let (ra, rb) = (r[a], r[b]);
                    for k in i..j {
                        let t = (k - a) as f32 / (b - a) as f32;
                        push(&mut out, scan, k, ra + t * (rb - ra), cfg);
                        out.interpolated += 1;
                    }
                }
                _ => out.dropped += j - i,
            }
            i = j;
            continue;
        }
        if is_valid(v, cfg) {
            push(&mut out, scan, i, v, cfg);
            prev_valid = Some(i);
        } else {
            out.dropped += 1;
            prev_valid = None;
        }
        i += 1;
    }
    if out.beams.is_empty() {
        return Err(ScanError::NoValidBeams { beams: r.len() });
    }
    Ok(out)
}

fn push(out: &mut Preprocessed, scan: &Scan2, i: usize, range_m: f32, cfg: &PreprocessConfig) {
    let hit = range_m <= cfg.clip_m;
    if !hit {
        out.clipped += 1;
    }
    out.beams.push(Beam {
        angle_rad: scan.angle_rad(i),
        range_m: range_m.min(cfg.clip_m),
        hit,
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scan(r: &[f32]) -> Scan2 {
        Scan2 {
            angle_min_rad: -1.0,
            angle_increment_rad: 0.1,
            ranges_m: r.to_vec(),
        }
    }

    #[test]
    fn clips_drops_infinities_and_interpolates_nans() {
        let cfg = PreprocessConfig::default();
        let s = scan(&[1.0, f32::NAN, f32::NAN, 4.0, f32::INFINITY, 10.0, 2.0]);
        let p = preprocess(&s, &cfg).unwrap();
        let ranges: Vec<f32> = p.beams.iter().map(|b| b.range_m).collect();
        assert_eq!(ranges, vec![1.0, 2.0, 3.0, 3.5, 3.5, 2.0]);
        let hits: Vec<bool> = p.beams.iter().map(|b| b.hit).collect();
        assert_eq!(hits, vec![true, true, true, false, false, true]);
        assert_eq!((p.interpolated, p.dropped, p.clipped), (2, 1, 2));
        // Angles keep their beam index (the infinite beam 4 is gone).
        assert!((p.beams[4].angle_rad - (-1.0 + 0.5)).abs() < 1e-12);
    }

    #[test]
    fn nan_at_the_edges_or_next_to_infinity_is_dropped() {
        let cfg = PreprocessConfig::default();
        let s = scan(&[f32::NAN, 1.0, f32::NAN, f32::INFINITY, 2.0, f32::NAN]);
        let p = preprocess(&s, &cfg).unwrap();
        assert_eq!(p.beams.len(), 2);
        assert_eq!((p.interpolated, p.dropped), (0, 4));
    }

    #[test]
    fn all_nan_scan_is_an_error() {
        let cfg = PreprocessConfig::default();
        let s = scan(&[f32::NAN; 682]);
        assert_eq!(
            preprocess(&s, &cfg),
            Err(ScanError::NoValidBeams { beams: 682 })
        );
        assert!(preprocess(&scan(&[]), &cfg).is_err());
        assert!(preprocess(&scan(&[f32::INFINITY, 0.0]), &cfg).is_err());
    }

    #[test]
    fn bad_geometry_is_an_error() {
        let mut s = scan(&[1.0]);
        s.angle_increment_rad = f64::NAN;
        assert!(matches!(
            preprocess(&s, &PreprocessConfig::default()),
            Err(ScanError::Invalid(_))
        ));
    }
}
