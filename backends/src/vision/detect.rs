//! ArUco detection and marker pose.
//!
//! The pipeline for one frame:
//!
//! 1. Grey conversion (only of the region searched).
//! 2. `aruco::detect_markers` with `CORNER_REFINE_NONE`, optionally in ArUco3 fast mode
//!    ([`Aruco3`]) and optionally only in a crop around the previous detections
//!    ([`RoiConfig`]), falling back to the full frame when the crop shows nothing and
//!    searching the full frame anyway every few frames, so that a marker coming into
//!    view outside the crop is found within a bounded time.
//! 3. Corner refinement ([`Refinement::Adaptive`] by default): `cornerSubPix` with a
//!    half-window of `clamp(round(shortest_edge_px / 12), 1, 5)` pixels, so the window
//!    never spans more than about one bit cell. OpenCV 4.6's own `CORNER_REFINE_SUBPIX`
//!    uses one fixed window, which breaks once the cells shrink under about 10 px.
//! 4. Pose by `solvePnPGeneric` with `SOLVEPNP_IPPE_SQUARE`, which returns both
//!    solutions of the planar ambiguity with their reprojection errors; the lower error
//!    is reported as the pose and the other as [`Detection::alternative`], so that a
//!    caller who knows roughly where it should be can pick with [`choose_solution`].
//!
//! Poses are `camera_from_face`: the face frame of `waymark_maps::markers` (origin at
//! the centre of the black square, x right, y up, z out of the face) in OpenCV's camera
//! frame (x right, y down, z forward), metres.

use std::num::NonZeroU32;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use opencv::core::{
    Mat, Point2f, Point3f, Ptr, Rect, Size, TermCriteria, TermCriteria_Type, ToInputArray, Vector,
};
use opencv::prelude::*;
use opencv::{aruco, calib3d, imgproc};
use waymark_maps::pose::Pose3;

use super::{Dictionary, Intrinsics, VisionError, cv};

/// Two IPPE solutions whose reprojection errors are within this ratio are ambiguous:
/// [`choose_solution`] then prefers the one nearer the expected pose.
pub const AMBIGUITY_RATIO: f64 = 1.5;

/// OpenCV's `minMarkerDistanceRate` (4.6 default 0.05); see [`Detector::new`].
const MIN_MARKER_DISTANCE_RATE: f64 = 0.01;

/// How detected corners are refined.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
#[non_exhaustive]
pub enum Refinement {
    /// Integer corners as the detector found them (OpenCV 4.6's default): cm-level
    /// errors at 3 m.
    None,
    /// `cornerSubPix` with a half-window of `clamp(round(shortest_edge_px / 12), 1, 5)`.
    #[default]
    Adaptive,
    /// OpenCV's `CORNER_REFINE_SUBPIX` with a fixed half-window, pixels (OpenCV's
    /// default is 5).
    Subpix {
        /// Half-window, pixels.
        win_px: i32,
    },
}

/// ArUco3 fast mode (Romero-Ramirez et al. 2018): the image is downscaled so that the
/// smallest marker to be found becomes 32 px, and thresholding runs on the small image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aruco3 {
    /// Side in pixels of the smallest marker that must still be found; OpenCV's
    /// `minMarkerLengthRatioOriginalImg` is this over the larger side of the image
    /// searched (the crop, in ROI mode).
    pub min_side_px: f64,
}

/// The default of [`RoiConfig::full_frame_every_frames`]: every fourth frame is
/// searched whole.
pub const DEFAULT_FULL_FRAME_EVERY_FRAMES: NonZeroU32 = match NonZeroU32::new(4) {
    Some(n) => n,
    None => NonZeroU32::MIN,
};

/// Region-of-interest tracking: search a crop around the previous detections first,
/// and the whole frame on a schedule.
///
/// A crop shows only the markers that were already found: a marker that comes into
/// view elsewhere in the frame — the nearer cuboid the tracker hands over to, a second
/// cuboid whose co-observation checks the map — is not searched for while the crop
/// keeps finding something. So every [`full_frame_every_frames`](Self::full_frame_every_frames)-th
/// frame is searched whole, whatever the crop would show; and a crop that shows
/// nothing still falls back to the whole frame at once.
///
/// **The bound.** At most `full_frame_every_frames − 1` frames in a row are searched
/// only in the crop, so a marker anywhere in the frame is searched for within
/// `full_frame_every_frames − 1` frame intervals of coming into view. The default, 4,
/// makes that 3 frames: 0.2 s at the simulated camera's 15 Hz, 0.1 s at 30 Hz, and
/// 0.3 s at 10 Hz (a detector falling behind). That is within the tracker's
/// `lost_after_s` (0.3 s by default), the time it lets pass without a measurement of
/// what it holds before it gives up on it: the cuboid a hand-over turns the turret to
/// (chosen from the database, before the camera sees it) is measured no later than the
/// tracker would notice that it is not. The cost: one frame in four pays the
/// full-frame price (see the `vision` bench: this mixed schedule is the realistic
/// figure, the crop-only one a best case). A schedule in frames rather than seconds,
/// because the detector has no clock (it also reads files and image sequences) and
/// its share of CPU is then fixed; the bound in seconds scales with the frame rate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RoiConfig {
    /// Margin added on each side of the previous detections' bounding box, as a
    /// fraction of the box's larger side.
    pub margin: f64,
    /// Smallest margin, pixels.
    pub min_margin_px: i32,
    /// Every this-many-th frame is searched whole even when the crop would find
    /// markers (1: every frame; `NonZeroU32::MAX`: only when the crop finds nothing,
    /// the best case the bench times). Default [`DEFAULT_FULL_FRAME_EVERY_FRAMES`].
    pub full_frame_every_frames: NonZeroU32,
}

impl Default for RoiConfig {
    fn default() -> Self {
        RoiConfig {
            margin: 0.5,
            min_margin_px: 24,
            full_frame_every_frames: DEFAULT_FULL_FRAME_EVERY_FRAMES,
        }
    }
}

/// How to detect.
#[derive(Clone, Debug, PartialEq)]
pub struct DetectorConfig {
    /// The dictionary printed on the markers.
    pub dictionary: Dictionary,
    /// Side of the black square, metres.
    pub marker_length_m: f64,
    /// Corner refinement.
    pub refinement: Refinement,
    /// ArUco3 fast mode; `None`: classic detection.
    pub aruco3: Option<Aruco3>,
    /// Region-of-interest tracking; `None`: always the full frame.
    pub roi: Option<RoiConfig>,
}

impl DetectorConfig {
    /// Classic full-frame detection with adaptive refinement.
    pub fn new(dictionary: Dictionary, marker_length_m: f64) -> Self {
        DetectorConfig {
            dictionary,
            marker_length_m,
            refinement: Refinement::Adaptive,
            aruco3: None,
            roi: None,
        }
    }
}

/// One pose of a marker.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseSolution {
    /// The face in the camera frame.
    pub camera_from_face: Pose3,
    /// OpenCV's Rodrigues rotation vector, radians.
    pub rvec: [f64; 3],
    /// OpenCV's translation, metres, camera frame.
    pub tvec: [f64; 3],
    /// RMS reprojection error of the four corners, pixels.
    pub reprojection_error_px: f64,
}

impl PoseSolution {
    /// From OpenCV's `rvec` / `tvec`.
    pub fn from_rvec_tvec(rvec: [f64; 3], tvec: [f64; 3], reprojection_error_px: f64) -> Self {
        PoseSolution {
            camera_from_face: pose_from_rvec_tvec(rvec, tvec),
            rvec,
            tvec,
            reprojection_error_px,
        }
    }
}

/// A Rodrigues vector and a translation as an isometry (`R·p + t`).
pub fn pose_from_rvec_tvec(rvec: [f64; 3], tvec: [f64; 3]) -> Pose3 {
    let rotation = UnitQuaternion::from_scaled_axis(Vector3::from(rvec));
    Isometry3::from_parts(Translation3::from(Vector3::from(tvec)), rotation)
}

/// One detected marker.
#[derive(Clone, Debug, PartialEq)]
pub struct Detection {
    /// The marker's id in the dictionary.
    pub aruco_id: u32,
    /// Refined corners in ArUco order (the marker's top-left, top-right, bottom-right,
    /// bottom-left), pixels in the (distorted) image.
    pub corners: [[f64; 2]; 4],
    /// Shortest edge of the corner quadrilateral, pixels.
    pub side_px: f64,
    /// The pose with the lower reprojection error.
    pub camera_from_face: Pose3,
    /// Its Rodrigues vector.
    pub rvec: [f64; 3],
    /// Its translation, metres.
    pub tvec: [f64; 3],
    /// Its RMS reprojection error, pixels.
    pub reprojection_error_px: f64,
    /// The other IPPE solution (the planar ambiguity), when there is one.
    pub alternative: Option<Pose3>,
    /// Every solution, lowest reprojection error first (for [`choose_solution`]).
    pub solutions: Vec<PoseSolution>,
}

/// Picks a solution of the planar ambiguity.
///
/// The lowest reprojection error wins, unless an `expected` pose is given and the next
/// best is within [`AMBIGUITY_RATIO`] of it: then the solution whose rotation is
/// nearest the expected rotation wins. `expected` is what the marker database and the
/// previous pose predict for `camera_from_face`. `None` only for an empty slice.
pub fn choose_solution<'a>(
    solutions: &'a [PoseSolution],
    expected: Option<&Pose3>,
) -> Option<&'a PoseSolution> {
    let best = solutions
        .iter()
        .min_by(|a, b| a.reprojection_error_px.total_cmp(&b.reprojection_error_px))?;
    let Some(expected) = expected else {
        return Some(best);
    };
    let limit = best.reprojection_error_px * AMBIGUITY_RATIO;
    solutions
        .iter()
        .filter(|s| s.reprojection_error_px <= limit)
        .min_by(|a, b| {
            let da = expected.rotation.angle_to(&a.camera_from_face.rotation);
            let db = expected.rotation.angle_to(&b.camera_from_face.rotation);
            da.total_cmp(&db)
        })
        .or(Some(best))
}

/// An ArUco detector with pose, holding its OpenCV state and the region of interest.
pub struct Detector {
    config: DetectorConfig,
    dictionary: Ptr<aruco::Dictionary>,
    params: Ptr<aruco::DetectorParameters>,
    camera_matrix: Mat,
    distortion: Mat,
    object_points: Vector<Point3f>,
    roi: Option<Rect>,
    /// Frames in a row searched only in the crop.
    crop_only_frames: u32,
    /// Whether the last [`Detector::detect`] searched the whole frame.
    searched_full_frame: bool,
    gray: Mat,
}

impl Detector {
    /// A detector for one camera.
    pub fn new(config: DetectorConfig, intrinsics: &Intrinsics) -> Result<Self, VisionError> {
        if !(config.marker_length_m > 0.0 && config.marker_length_m.is_finite()) {
            return Err(VisionError::InvalidConfig(format!(
                "marker length must be positive, got {} m",
                config.marker_length_m
            )));
        }
        if let Some(a) = config.aruco3
            && !(a.min_side_px >= 4.0 && a.min_side_px.is_finite())
        {
            return Err(VisionError::InvalidConfig(format!(
                "the ArUco3 smallest marker side must be at least 4 px, got {}",
                a.min_side_px
            )));
        }
        if let Some(r) = config.roi
            && !(r.margin >= 0.0 && r.margin.is_finite() && r.min_margin_px >= 0)
        {
            return Err(VisionError::InvalidConfig(format!(
                "the region-of-interest margin must be non-negative, got {} and {} px",
                r.margin, r.min_margin_px
            )));
        }
        let dictionary = config.dictionary.load()?;
        let mut params =
            aruco::DetectorParameters::create().map_err(cv("creating detector parameters"))?;
        match config.refinement {
            Refinement::Subpix { win_px } => {
                params.set_corner_refinement_method(aruco::CORNER_REFINE_SUBPIX);
                params.set_corner_refinement_win_size(win_px.max(1));
            }
            Refinement::None | Refinement::Adaptive => {
                params.set_corner_refinement_method(aruco::CORNER_REFINE_NONE);
            }
        }
        if config.aruco3.is_some() {
            params.set_use_aruco3_detection(true);
        }
        // OpenCV 4.6 merges candidates closer than this (0.05 of the perimeter by
        // default) and can keep the wrong one of a nested pair, losing markers whose
        // white interior touches the border (marker 341 of the ArUco sample board).
        // Keep them all and drop same-id duplicates ourselves ([`dedup`]).
        params.set_min_marker_distance_rate(MIN_MARKER_DISTANCE_RATE);
        let h = (config.marker_length_m / 2.0) as f32;
        let object_points = Vector::from_slice(&[
            Point3f::new(-h, h, 0.0),
            Point3f::new(h, h, 0.0),
            Point3f::new(h, -h, 0.0),
            Point3f::new(-h, -h, 0.0),
        ]);
        Ok(Detector {
            camera_matrix: intrinsics.camera_matrix_mat()?,
            distortion: intrinsics.distortion_mat()?,
            config,
            dictionary,
            params,
            object_points,
            roi: None,
            crop_only_frames: 0,
            searched_full_frame: false,
            gray: Mat::default(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &DetectorConfig {
        &self.config
    }

    /// The crop that the next [`detect`](Self::detect) searches first, `[x, y, w, h]`
    /// pixels (`None`: the full frame).
    pub fn roi(&self) -> Option<[i32; 4]> {
        self.roi.map(|r| [r.x, r.y, r.width, r.height])
    }

    /// Forgets the previous detections: the next frame is searched whole.
    pub fn reset_roi(&mut self) {
        self.roi = None;
        self.crop_only_frames = 0;
    }

    /// Whether the last [`detect`](Self::detect) searched the whole frame (always
    /// outside ROI mode; in ROI mode on the schedule of
    /// [`RoiConfig::full_frame_every_frames`] and whenever the crop showed nothing).
    /// When it did not, a marker missing from its answer may simply lie outside the
    /// crop: only a whole-frame search is evidence that a marker is not in view.
    pub fn searched_full_frame(&self) -> bool {
        self.searched_full_frame
    }

    /// Detects the markers in a BGR, BGRA or grey frame, with their poses.
    ///
    /// In ROI mode this searches the crop around the previous detections first, and
    /// the full frame when the crop shows no marker or when the schedule says so (see
    /// [`RoiConfig`]).
    pub fn detect(&mut self, image: &Mat) -> Result<Vec<Detection>, VisionError> {
        let full = Rect::new(0, 0, image.cols(), image.rows());
        if image.empty() {
            return Err(VisionError::InvalidConfig("the image is empty".into()));
        }
        if let (Some(roi_cfg), Some(prev)) = (self.config.roi, self.roi)
            && self.crop_only_frames.saturating_add(1) < roi_cfg.full_frame_every_frames.get()
        {
            let crop = expand(prev, roi_cfg, full);
            if crop != full {
                let found = self.detect_in(image, crop)?;
                if !found.is_empty() {
                    self.roi = bounding_box(&found, full);
                    self.crop_only_frames += 1;
                    self.searched_full_frame = false;
                    return Ok(found);
                }
            }
        }
        self.crop_only_frames = 0;
        self.searched_full_frame = true;
        let found = self.detect_in(image, full)?;
        self.roi = if self.config.roi.is_some() {
            bounding_box(&found, full)
        } else {
            None
        };
        Ok(found)
    }

    /// Detection, refinement and pose in one rectangle of the image.
    fn detect_in(&mut self, image: &Mat, rect: Rect) -> Result<Vec<Detection>, VisionError> {
        let whole =
            rect.x == 0 && rect.y == 0 && rect.width == image.cols() && rect.height == image.rows();
        let channels = image.channels();
        if whole {
            if channels == 1 {
                return self.detect_gray(image, rect);
            }
            to_gray(image, channels, &mut self.gray)?;
        } else {
            let view = Mat::roi(image, rect).map_err(cv("cropping the region of interest"))?;
            if channels == 1 {
                view.copy_to(&mut self.gray)
                    .map_err(cv("cropping the region of interest"))?;
            } else {
                to_gray(&view, channels, &mut self.gray)?;
            }
        }
        let gray = std::mem::take(&mut self.gray);
        let found = self.detect_gray(&gray, rect);
        self.gray = gray;
        found
    }

    fn detect_gray(
        &mut self,
        gray: &(impl ToInputArray + MatTraitConst),
        rect: Rect,
    ) -> Result<Vec<Detection>, VisionError> {
        if let Some(a) = self.config.aruco3 {
            let larger = f64::from(gray.cols().max(gray.rows())).max(1.0);
            self.params
                .set_min_marker_length_ratio_original_img((a.min_side_px / larger).min(1.0) as f32);
        }
        let mut corners = Vector::<Vector<Point2f>>::new();
        let mut ids = Vector::<i32>::new();
        let mut rejected = Vector::<Vector<Point2f>>::new();
        aruco::detect_markers(
            gray,
            &self.dictionary,
            &mut corners,
            &mut ids,
            &self.params,
            &mut rejected,
        )
        .map_err(cv("detecting markers"))?;
        let criteria = TermCriteria::new(
            TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
            30,
            0.01,
        )
        .map_err(cv("refining corners"))?;
        let (dx, dy) = (rect.x as f32, rect.y as f32);
        let mut out = Vec::with_capacity(ids.len());
        for (id, mut quad) in dedup(&ids, &corners) {
            if quad.len() != 4 {
                continue;
            }
            if self.config.refinement == Refinement::Adaptive {
                let w = (shortest_edge(&quad) / 12.0).round().clamp(1.0, 5.0) as i32;
                imgproc::corner_sub_pix(
                    gray,
                    &mut quad,
                    Size::new(w, w),
                    Size::new(-1, -1),
                    criteria,
                )
                .map_err(cv("refining corners"))?;
            }
            let mut image_points = Vector::<Point2f>::with_capacity(4);
            for p in quad.iter() {
                image_points.push(Point2f::new(p.x + dx, p.y + dy));
            }
            let solutions = self.solve(&image_points)?;
            let Some(best) = solutions.first().copied() else {
                continue;
            };
            let mut c = [[0.0; 2]; 4];
            for (slot, p) in c.iter_mut().zip(image_points.iter()) {
                *slot = [f64::from(p.x), f64::from(p.y)];
            }
            let Ok(aruco_id) = u32::try_from(id) else {
                continue;
            };
            out.push(Detection {
                aruco_id,
                side_px: shortest_edge(&image_points),
                corners: c,
                camera_from_face: best.camera_from_face,
                rvec: best.rvec,
                tvec: best.tvec,
                reprojection_error_px: best.reprojection_error_px,
                alternative: solutions.get(1).map(|s| s.camera_from_face),
                solutions,
            });
        }
        out.sort_by_key(|d| d.aruco_id);
        Ok(out)
    }

    /// Both IPPE solutions for one marker, lowest reprojection error first.
    fn solve(&self, image_points: &Vector<Point2f>) -> Result<Vec<PoseSolution>, VisionError> {
        let mut rvecs = Vector::<Mat>::new();
        let mut tvecs = Vector::<Mat>::new();
        let mut errors = Mat::default();
        calib3d::solve_pnp_generic(
            &self.object_points,
            image_points,
            &self.camera_matrix,
            &self.distortion,
            &mut rvecs,
            &mut tvecs,
            false,
            calib3d::SolvePnPMethod::SOLVEPNP_IPPE_SQUARE,
            &Mat::default(),
            &Mat::default(),
            &mut errors,
        )
        .map_err(cv("solving the marker pose"))?;
        let mut errors64 = Mat::default();
        if !errors.empty() {
            errors
                .convert_to(&mut errors64, opencv::core::CV_64F, 1.0, 0.0)
                .map_err(cv("reading reprojection errors"))?;
        }
        let errs: Vec<f64> = if errors64.empty() {
            Vec::new()
        } else {
            errors64
                .reshape(1, 1)
                .and_then(|m| m.data_typed::<f64>().map(<[f64]>::to_vec))
                .map_err(cv("reading reprojection errors"))?
        };
        let mut out = Vec::with_capacity(rvecs.len());
        for (i, (r, t)) in rvecs.iter().zip(tvecs.iter()).enumerate() {
            let rvec = vec3(&r).map_err(cv("reading the rotation"))?;
            let tvec = vec3(&t).map_err(cv("reading the translation"))?;
            let e = errs.get(i).copied().unwrap_or(f64::NAN);
            out.push(PoseSolution::from_rvec_tvec(rvec, tvec, e));
        }
        out.sort_by(|a, b| a.reprojection_error_px.total_cmp(&b.reprojection_error_px));
        Ok(out)
    }
}

fn to_gray(image: &impl ToInputArray, channels: i32, gray: &mut Mat) -> Result<(), VisionError> {
    let code = match channels {
        3 => imgproc::COLOR_BGR2GRAY,
        4 => imgproc::COLOR_BGRA2GRAY,
        n => {
            return Err(VisionError::InvalidConfig(format!(
                "images must have 1, 3 or 4 channels, got {n}"
            )));
        }
    };
    imgproc::cvt_color_def(image, gray, code).map_err(cv("converting to grey"))
}

/// A 3×1 or 1×3 `Mat` (CV_64F or CV_32F) as an array.
fn vec3(m: &Mat) -> opencv::Result<[f64; 3]> {
    let mut m64 = Mat::default();
    m.convert_to(&mut m64, opencv::core::CV_64F, 1.0, 0.0)?;
    let m64 = m64.reshape(1, 1)?;
    let d = m64.data_typed::<f64>()?;
    match d {
        [a, b, c] => Ok([*a, *b, *c]),
        _ => Err(opencv::Error::new(
            opencv::core::StsBadSize,
            format!("expected 3 values, got {}", d.len()),
        )),
    }
}

/// One candidate per id and place: of two detections of the same id whose centres are
/// closer than half the smaller one's shortest edge (the same marker found at two
/// thresholds), the one with the longer perimeter (the outer edge of the border) stays.
fn dedup(ids: &Vector<i32>, corners: &Vector<Vector<Point2f>>) -> Vec<(i32, Vector<Point2f>)> {
    struct Kept {
        id: i32,
        quad: Vector<Point2f>,
        centre: [f64; 2],
        side: f64,
        perimeter: f64,
    }
    let mut kept: Vec<Kept> = Vec::with_capacity(ids.len());
    for (id, quad) in ids.iter().zip(corners.iter()) {
        let pts = quad.to_vec();
        if pts.len() != 4 {
            continue;
        }
        let k = Kept {
            id,
            centre: [
                pts.iter().map(|p| f64::from(p.x)).sum::<f64>() / 4.0,
                pts.iter().map(|p| f64::from(p.y)).sum::<f64>() / 4.0,
            ],
            side: shortest_edge(&quad),
            perimeter: perimeter(&pts),
            quad,
        };
        let same = kept.iter().position(|o| {
            o.id == k.id
                && (o.centre[0] - k.centre[0]).hypot(o.centre[1] - k.centre[1])
                    < 0.5 * o.side.min(k.side)
        });
        match same {
            Some(i) if kept[i].perimeter >= k.perimeter => {}
            Some(i) => kept[i] = k,
            None => kept.push(k),
        }
    }
    kept.into_iter().map(|k| (k.id, k.quad)).collect()
}

fn perimeter(p: &[Point2f]) -> f64 {
    (0..p.len())
        .map(|i| {
            let (a, b) = (p[i], p[(i + 1) % p.len()]);
            f64::from(a.x - b.x).hypot(f64::from(a.y - b.y))
        })
        .sum()
}

fn shortest_edge(quad: &Vector<Point2f>) -> f64 {
    let p: Vec<Point2f> = quad.to_vec();
    (0..p.len())
        .map(|i| {
            let (a, b) = (p[i], p[(i + 1) % p.len()]);
            f64::from(a.x - b.x).hypot(f64::from(a.y - b.y))
        })
        .fold(f64::INFINITY, f64::min)
}

/// The bounding box of all detections' corners (`None` without detections).
fn bounding_box(found: &[Detection], full: Rect) -> Option<Rect> {
    let mut it = found.iter().flat_map(|d| d.corners.iter());
    let first = it.next()?;
    let (mut x0, mut y0, mut x1, mut y1) = (first[0], first[1], first[0], first[1]);
    for c in it {
        x0 = x0.min(c[0]);
        y0 = y0.min(c[1]);
        x1 = x1.max(c[0]);
        y1 = y1.max(c[1]);
    }
    let r = Rect::new(
        x0.floor() as i32,
        y0.floor() as i32,
        (x1.ceil() - x0.floor()) as i32 + 1,
        (y1.ceil() - y0.floor()) as i32 + 1,
    );
    Some(r & full)
}

/// The crop searched first: the previous box plus its margin, inside the frame.
fn expand(prev: Rect, cfg: RoiConfig, full: Rect) -> Rect {
    let side = f64::from(prev.width.max(prev.height));
    let m = ((side * cfg.margin).round() as i32).max(cfg.min_margin_px);
    let r = Rect::new(
        prev.x - m,
        prev.y - m,
        prev.width + 2 * m,
        prev.height + 2 * m,
    );
    r & full
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Point3};
    use opencv::core::{self, Scalar};
    use std::path::{Path, PathBuf};

    const W: i32 = 1280;
    const H: i32 = 720;

    fn intrinsics() -> Intrinsics {
        Intrinsics::pinhole(1000.0, 1000.0, 640.0, 360.0)
    }

    /// Renders marker `id` of DICT_4X4_50 (side `len_m`) at `camera_from_face` into a
    /// grey frame: 4× supersampled warp, then area downscaling.
    fn render(id: i32, len_m: f64, camera_from_face: &Pose3) -> Mat {
        let dict = Dictionary::Dict4x4_50.load().unwrap();
        let (n, m) = (240, 60);
        let mut marker = Mat::default();
        aruco::draw_marker(&dict, id, n, &mut marker, 1).unwrap();
        let mut tex = Mat::default();
        core::copy_make_border(
            &marker,
            &mut tex,
            m,
            m,
            m,
            m,
            core::BORDER_CONSTANT,
            Scalar::all(255.0),
        )
        .unwrap();
        let ss = 4.0;
        let k = intrinsics().camera_matrix;
        let k_hi = Matrix3::new(
            k[(0, 0)] * ss,
            0.0,
            ss * (k[(0, 2)] + 0.5) - 0.5,
            0.0,
            k[(1, 1)] * ss,
            ss * (k[(1, 2)] + 0.5) - 0.5,
            0.0,
            0.0,
            1.0,
        );
        let r = camera_from_face.rotation.to_rotation_matrix();
        let t = camera_from_face.translation.vector;
        let rt =
            Matrix3::from_columns(&[r.matrix().column(0).into(), r.matrix().column(1).into(), t]);
        // Texture pixel centres → face metres (x right, y up).
        let s = len_m / f64::from(n);
        let o = f64::from(m) - 0.5;
        let a = Matrix3::new(
            s,
            0.0,
            -o * s - len_m / 2.0,
            0.0,
            -s,
            o * s + len_m / 2.0,
            0.0,
            0.0,
            1.0,
        );
        let h = k_hi * rt * a;
        let rows: Vec<[f64; 3]> = (0..3).map(|i| [h[(i, 0)], h[(i, 1)], h[(i, 2)]]).collect();
        let h_mat = Mat::from_slice_2d(&rows).unwrap();
        let mut hi = Mat::default();
        imgproc::warp_perspective(
            &tex,
            &mut hi,
            &h_mat,
            Size::new(W * 4, H * 4),
            imgproc::INTER_LINEAR,
            core::BORDER_CONSTANT,
            Scalar::all(110.0),
        )
        .unwrap();
        let mut img = Mat::default();
        imgproc::resize(
            &hi,
            &mut img,
            Size::new(W, H),
            0.0,
            0.0,
            imgproc::INTER_AREA,
        )
        .unwrap();
        img
    }

    fn project(camera_from_face: &Pose3, p: [f64; 2]) -> [f64; 2] {
        let k = intrinsics().camera_matrix;
        let q = camera_from_face * Point3::new(p[0], p[1], 0.0);
        [
            k[(0, 0)] * q.x / q.z + k[(0, 2)],
            k[(1, 1)] * q.y / q.z + k[(1, 2)],
        ]
    }

    fn truth() -> Pose3 {
        // 2 m ahead, a little right and up, turned 30° about the vertical, 10° pitch.
        // The face's z points back at the camera: rotate a face-on pose (z towards −z_cam).
        let face_on = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let turn = UnitQuaternion::from_euler_angles(10f64.to_radians(), 30f64.to_radians(), 0.0);
        Isometry3::from_parts(Translation3::new(0.15, -0.05, 2.0), turn * face_on)
    }

    #[test]
    fn rvec_becomes_the_same_rotation_as_rodrigues() {
        let rvec = [0.3, -1.2, 2.0];
        let pose = pose_from_rvec_tvec(rvec, [1.0, 2.0, 3.0]);
        let mut rmat = Mat::default();
        calib3d::rodrigues_def(&Mat::from_slice(&rvec).unwrap(), &mut rmat).unwrap();
        let r = pose.rotation.to_rotation_matrix();
        for i in 0..3 {
            for j in 0..3 {
                assert!(
                    (r[(i, j)] - *rmat.at_2d::<f64>(i as i32, j as i32).unwrap()).abs() < 1e-12
                );
            }
        }
        assert_eq!(pose.translation.vector, Vector3::new(1.0, 2.0, 3.0));
    }

    #[test]
    fn finds_a_rendered_marker_with_its_pose_and_both_solutions() {
        let truth = truth();
        let img = render(7, 0.20, &truth);
        let mut det = Detector::new(
            DetectorConfig::new(Dictionary::Dict4x4_50, 0.20),
            &intrinsics(),
        )
        .unwrap();
        let found = det.detect(&img).unwrap();
        assert_eq!(found.len(), 1, "{found:?}");
        let d = &found[0];
        assert_eq!(d.aruco_id, 7);
        let h = 0.10;
        for (c, p) in d.corners.iter().zip([[-h, h], [h, h], [h, -h], [-h, -h]]) {
            let e = project(&truth, p);
            assert!(
                (c[0] - e[0]).hypot(c[1] - e[1]) < 0.3,
                "corner {c:?} vs {e:?}"
            );
        }
        let dt = (d.camera_from_face.translation.vector - truth.translation.vector).norm();
        assert!(dt < 0.01, "translation off by {dt} m");
        let dr = d
            .camera_from_face
            .rotation
            .angle_to(&truth.rotation)
            .to_degrees();
        assert!(dr < 2.0, "rotation off by {dr}°");
        assert_eq!(d.solutions.len(), 2);
        assert!(d.alternative.is_some());
        assert!(d.reprojection_error_px < 0.5);
        assert!(d.solutions[0].reprojection_error_px <= d.solutions[1].reprojection_error_px);
        assert!(d.side_px > 80.0 && d.side_px < 100.0, "{}", d.side_px);
        // Without ROI mode nothing is remembered.
        assert_eq!(det.roi(), None);
    }

    #[test]
    fn bgr_input_gives_the_same_answer() {
        let img = render(3, 0.20, &truth());
        let mut bgr = Mat::default();
        imgproc::cvt_color_def(&img, &mut bgr, imgproc::COLOR_GRAY2BGR).unwrap();
        let mut det = Detector::new(
            DetectorConfig::new(Dictionary::Dict4x4_50, 0.20),
            &intrinsics(),
        )
        .unwrap();
        let a = det.detect(&img).unwrap();
        let b = det.detect(&bgr).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn roi_mode_tracks_in_a_crop_and_falls_back_to_the_full_frame() {
        let truth = truth();
        let img = render(7, 0.20, &truth);
        let mut config = DetectorConfig::new(Dictionary::Dict4x4_50, 0.20);
        config.roi = Some(RoiConfig::default());
        let mut det = Detector::new(config, &intrinsics()).unwrap();
        let full = det.detect(&img).unwrap();
        let roi = det.roi().unwrap();
        assert!(roi[2] < W / 4 && roi[3] < H / 4, "{roi:?}");
        let tracked = det.detect(&img).unwrap();
        assert_eq!(tracked.len(), 1);
        for (a, b) in full[0].corners.iter().zip(tracked[0].corners.iter()) {
            assert!((a[0] - b[0]).hypot(a[1] - b[1]) < 0.05, "{a:?} vs {b:?}");
        }
        // The marker moved far away from the crop: found through the full frame.
        let moved = Isometry3::from_parts(Translation3::new(-0.5, 0.2, 2.0), truth.rotation);
        let img2 = render(7, 0.20, &moved);
        let found = det.detect(&img2).unwrap();
        assert_eq!(found.len(), 1);
        assert!(det.roi().unwrap()[0] < roi[0]);
        // Nothing at all: the region is forgotten.
        let blank =
            Mat::new_rows_cols_with_default(H, W, core::CV_8UC1, Scalar::all(110.0)).unwrap();
        assert!(det.detect(&blank).unwrap().is_empty());
        assert_eq!(det.roi(), None);
    }

    /// A rendered 1280×720 frame (the sim camera's renderer) of one face per cuboid at
    /// `(x, y)` metres ahead and to the left of a camera at the origin looking along
    /// world +x, each face turned to the camera. `seed` varies the noise.
    fn scene(cuboids: &[(u32, f64, f64)], seed: u64) -> Mat {
        use crate::sim::camera::{RenderConfig, facing_scene, render_frame};
        let (db, world_from_camera) = facing_scene(cuboids, 1.8);
        let cfg = RenderConfig {
            width_px: W as u32,
            height_px: H as u32,
            noise_seed: seed,
            ..RenderConfig::default()
        };
        render_frame(&db, &world_from_camera, &intrinsics(), &cfg).unwrap()
    }

    /// The review's defect: in ROI mode a marker that stays in view kept the crop on
    /// itself, so a second marker coming into view elsewhere (the nearer cuboid of a
    /// hand-over) was never searched for. With the schedule it is found within
    /// `full_frame_every_frames − 1` frames, and from then on the crop holds both.
    #[test]
    fn roi_mode_finds_a_marker_that_comes_into_view_outside_the_crop() {
        let every = DEFAULT_FULL_FRAME_EVERY_FRAMES.get();
        assert_eq!(RoiConfig::default().full_frame_every_frames.get(), every);
        let tracked = (7, 3.0, 0.6); // 3 m ahead, 200 px left of the centre
        let nearer = (3, 2.0, -0.6); // 2 m ahead, 300 px right of the centre
        let mut config = DetectorConfig::new(Dictionary::Dict4x4_50, 0.20);
        config.roi = Some(RoiConfig::default());
        let mut det = Detector::new(config, &intrinsics()).unwrap();
        let ids = |found: &[Detection]| found.iter().map(|d| d.aruco_id).collect::<Vec<_>>();
        // The tracked marker alone: found in the full frame, then in its crop; the last
        // of these frames is a scheduled full-frame search (the worst case for what
        // comes into view next).
        for k in 0..=every {
            let found = det.detect(&scene(&[tracked], u64::from(k))).unwrap();
            assert_eq!(ids(&found), [7], "frame {k}");
        }
        let roi = det.roi().unwrap();
        assert!(roi[2] < W / 4 && roi[3] < H / 4, "{roi:?}");
        // The nearer marker comes into view outside the crop.
        let mut first_seen = None;
        let mut searched_whole = Vec::new();
        for k in 0..3 * every {
            let found = det
                .detect(&scene(&[tracked, nearer], 10 + u64::from(k)))
                .unwrap();
            searched_whole.push(det.searched_full_frame());
            assert!(ids(&found).contains(&7), "frame {k}: {:?}", ids(&found));
            if ids(&found).contains(&3) {
                first_seen.get_or_insert(k);
            } else {
                assert!(first_seen.is_none(), "lost again at frame {k}");
                assert!(!det.searched_full_frame(), "frame {k}");
            }
        }
        let first_seen = first_seen.unwrap_or_else(|| {
            panic!(
                "the nearer marker was never found in {} frames (full-frame searches: \
                 {searched_whole:?})",
                3 * every
            )
        });
        assert!(
            first_seen < every,
            "found {first_seen} frames after it came into view, bound {}",
            every - 1
        );
        assert_eq!(
            first_seen,
            every - 1,
            "the worst case, right after a full search"
        );
        // One whole-frame search in `every` frames, and only then.
        let expected: Vec<bool> = (1..=3 * every).map(|k| k % every == 0).collect();
        assert_eq!(searched_whole, expected);
        let roi = det.roi().unwrap();
        assert!(roi[2] > 400, "the crop now holds both markers: {roi:?}");
    }

    #[test]
    fn roi_mode_without_the_schedule_is_the_crop_only_best_case() {
        let mut config = DetectorConfig::new(Dictionary::Dict4x4_50, 0.20);
        config.roi = Some(RoiConfig {
            full_frame_every_frames: NonZeroU32::MAX,
            ..RoiConfig::default()
        });
        let mut det = Detector::new(config, &intrinsics()).unwrap();
        assert_eq!(det.detect(&scene(&[(7, 3.0, 0.6)], 0)).unwrap().len(), 1);
        assert!(det.searched_full_frame());
        for k in 1..6 {
            let found = det
                .detect(&scene(&[(7, 3.0, 0.6), (3, 2.0, -0.6)], k))
                .unwrap();
            assert_eq!(found.len(), 1, "frame {k}");
            assert!(!det.searched_full_frame());
        }
        // Every frame whole: both, each time.
        let mut config = DetectorConfig::new(Dictionary::Dict4x4_50, 0.20);
        config.roi = Some(RoiConfig {
            full_frame_every_frames: NonZeroU32::MIN,
            ..RoiConfig::default()
        });
        let mut det = Detector::new(config, &intrinsics()).unwrap();
        for k in 0..3 {
            let found = det
                .detect(&scene(&[(7, 3.0, 0.6), (3, 2.0, -0.6)], k))
                .unwrap();
            assert_eq!(found.len(), 2, "frame {k}");
            assert!(det.searched_full_frame());
        }
    }

    #[test]
    fn aruco3_fast_mode_finds_the_marker() {
        let truth = truth();
        let img = render(7, 0.20, &truth);
        let mut config = DetectorConfig::new(Dictionary::Dict4x4_50, 0.20);
        config.aruco3 = Some(Aruco3 { min_side_px: 40.0 });
        let mut det = Detector::new(config, &intrinsics()).unwrap();
        let found = det.detect(&img).unwrap();
        assert_eq!(found.len(), 1);
        let dt = (found[0].camera_from_face.translation.vector - truth.translation.vector).norm();
        assert!(dt < 0.02, "translation off by {dt} m");
    }

    #[test]
    fn choose_solution_uses_the_expected_pose_only_when_ambiguous() {
        let a = PoseSolution::from_rvec_tvec([0.0, 0.0, 0.0], [0.0, 0.0, 2.0], 0.40);
        let b = PoseSolution::from_rvec_tvec([0.0, 0.5, 0.0], [0.0, 0.0, 2.0], 0.50);
        let c = PoseSolution::from_rvec_tvec([0.0, 0.5, 0.0], [0.0, 0.0, 2.0], 0.90);
        let near_b = pose_from_rvec_tvec([0.0, 0.45, 0.0], [0.0, 0.0, 2.0]);
        assert_eq!(choose_solution(&[a, b], None), Some(&a));
        assert_eq!(choose_solution(&[b, a], None), Some(&a));
        assert_eq!(choose_solution(&[a, b], Some(&near_b)), Some(&b));
        // 0.9 / 0.4 > 1.5: not ambiguous, the expected pose does not override.
        assert_eq!(choose_solution(&[a, c], Some(&near_b)), Some(&a));
        assert_eq!(choose_solution(&[], Some(&near_b)), None);
    }

    #[test]
    fn detector_and_camera_can_move_to_a_worker_thread() {
        fn send<T: Send>() {}
        send::<Detector>();
        send::<super::super::OpenCvCamera>();
    }

    #[test]
    fn bad_configurations_are_refused() {
        let bad = DetectorConfig::new(Dictionary::Dict4x4_50, 0.0);
        assert!(matches!(
            Detector::new(bad, &intrinsics()),
            Err(VisionError::InvalidConfig(_))
        ));
    }

    // ---- The external check: OpenCV's own ArUco test images. ----

    fn aruco_data(rel: &str) -> Option<PathBuf> {
        let p = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../shared/data/aruco")
            .join(rel);
        if p.exists() {
            Some(p)
        } else {
            eprintln!("skipping: {} is absent", p.display());
            None
        }
    }

    /// `id → corners` from an expected.yml (OpenCV FileStorage YAML 1.0: the `%YAML:1.0`
    /// line is not YAML 1.2, so it is dropped before parsing).
    fn expected_corners(path: &Path) -> Vec<(u32, [[f64; 2]; 4])> {
        let text = std::fs::read_to_string(path).unwrap();
        let body: String = text
            .lines()
            .filter(|l| !l.starts_with('%'))
            .collect::<Vec<_>>()
            .join("\n");
        let v: serde_norway::Value = serde_norway::from_str(&body).unwrap();
        let markers = v
            .get("Markers")
            .or_else(|| v.get("Board").and_then(|b| b.get("Markers")))
            .and_then(|m| m.as_sequence())
            .unwrap();
        markers
            .iter()
            .map(|m| {
                let id = m.get("id").and_then(|i| i.as_u64()).unwrap() as u32;
                let cs = m.get("corners").and_then(|c| c.as_sequence()).unwrap();
                let mut out = [[0.0; 2]; 4];
                for (o, c) in out.iter_mut().zip(cs) {
                    let c = c.as_sequence().unwrap();
                    *o = [c[0].as_f64().unwrap(), c[1].as_f64().unwrap()];
                }
                (id, out)
            })
            .collect()
    }

    fn external_check(dir: &str) {
        let (Some(image), Some(intr), Some(exp)) = (
            aruco_data(&format!("{dir}/image-test.png")),
            aruco_data(&format!("{dir}/intrinsics.yml")),
            aruco_data(&format!("{dir}/expected.yml")),
        ) else {
            return;
        };
        let intrinsics = Intrinsics::read(&intr).unwrap();
        let img = opencv::imgcodecs::imread_def(image.to_str().unwrap()).unwrap();
        let mut det = Detector::new(
            DetectorConfig::new(Dictionary::ArucoOriginal, 0.04),
            &intrinsics,
        )
        .unwrap();
        let found = det.detect(&img).unwrap();
        let expected = expected_corners(&exp);
        assert!(!expected.is_empty());
        let mut max_err: f64 = 0.0;
        for (id, corners) in &expected {
            let d = found.iter().find(|d| d.aruco_id == *id).unwrap_or_else(|| {
                panic!(
                    "{dir}: marker {id} not found; found {:?}",
                    found.iter().map(|d| d.aruco_id).collect::<Vec<_>>()
                )
            });
            for (c, e) in d.corners.iter().zip(corners) {
                let err = (c[0] - e[0]).hypot(c[1] - e[1]);
                max_err = max_err.max(err);
                assert!(
                    err < 1.5,
                    "{dir}: marker {id} corner {c:?} vs expected {e:?} ({err:.2} px)"
                );
            }
        }
        println!(
            "{dir}: {} of {} expected markers found ({} detected), max corner error {max_err:.3} px",
            expected.len(),
            expected.len(),
            found.len()
        );
    }

    #[test]
    fn external_check_single_markers() {
        external_check("single");
    }

    #[test]
    fn external_check_board() {
        external_check("board");
    }
}
