//! The rendered simulation camera (feature `opencv`): frames of the marker cuboids as
//! the turret camera would see them from a known pose, so that the real
//! [`Detector`] is tested on images whose truth is known.
//!
//! [`render_frame`] draws one grey 8-bit frame from `world_from_camera` (OpenCV optical
//! axes: x right, y down, z forward) and the [`MarkerDb`]:
//!
//! 1. A background of mild, smooth texture (seeded) on a diagonal brightness gradient.
//! 2. Each face that is in front of the camera and turned towards it, far to near (so
//!    nearer faces occlude): the dictionary's marker image (`aruco::draw_marker`, one
//!    black border bit) inside a white quiet zone, the printed square being
//!    [`RenderConfig::print_scale`] times the black square (1.25 by default), warped by
//!    the pinhole homography `H = K·[r1 r2 t]·A` into a patch rendered at
//!    [`RenderConfig::supersampling`]× (4 by default) and downscaled with area
//!    averaging. A face with any printed corner behind the near plane is skipped.
//! 3. Exposure gain, Gaussian blur (σ 0.5 px) and Gaussian grey noise (σ 2, seeded).
//!
//! Lens distortion is not rendered: detect with [`Intrinsics::pinhole`] intrinsics.
//!
//! **The quiet zone matters.** The demo cuboids have 25 cm faces for 20 cm markers (a
//! 1.25× print, 2.5 cm of white). Rendered that way on any surround darker than the
//! white, OpenCV 4.6 with default parameters loses the marker from 1 m to 4 m: the
//! outer edge of the white is a second square candidate whose corners lie within
//! `minMarkerDistanceRate` (0.05 of the perimeter) of the marker's, and the detector
//! keeps the outer one, which does not decode. At 6 m it is found again; with the rate
//! at 0.03 or below, or with a 1.5× print, it is found at every distance. waymark's
//! detector sets the rate to 0.01 (and drops same-id duplicates itself, see
//! `vision::detect`), so the default here is the demo's real 1.25× print, and a test
//! checks it is found at every range.
//!
//! [`SimCamera`] is the [`Camera`] that renders from the simulated body's true pose,
//! the rig geometry and the turret's current pan and tilt. [`accuracy_table`] measures
//! the raw detector's pose error against distance and viewing angle.

use std::sync::{Arc, Mutex, PoisonError};

use nalgebra::{Matrix3, Point3, Vector3};
use opencv::core::{self, Mat, Rect, Scalar, Size};
use opencv::prelude::*;
use opencv::{aruco, imgproc};
use waymark_maps::markers::{Cuboid, Face, MarkerDb, world_from_face};
use waymark_maps::placement::detection::{Detection, Sample as DetectionSample};
use waymark_maps::pose::{Pose3, lift};
use waymark_maps::survey::{RigGeometry, base_from_camera};

use super::world::SimContext;
use crate::vision::{
    Camera, CameraError, Detector, DetectorConfig, Dictionary, Frame, Intrinsics, Refinement,
    VisionError, cv,
};

/// How frames are rendered. Grey levels are on the 0–255 scale of the 8-bit output.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderConfig {
    /// Image width, pixels.
    pub width_px: u32,
    /// Image height, pixels.
    pub height_px: u32,
    /// Supersampling factor: faces are drawn at this many times the resolution, then
    /// area-averaged down (1 draws them directly).
    pub supersampling: u32,
    /// Side of the printed square (black square plus white quiet zone) over the side
    /// of the black square. 1.25 by default (the demo cuboids' 25 cm faces for 20 cm
    /// markers); with OpenCV 4.6's default `minMarkerDistanceRate` (0.05) such a narrow
    /// quiet zone loses the marker from 1 to 4 m (see the module docs).
    pub print_scale: f64,
    /// Grey level of the printed black.
    pub black_level: f64,
    /// Grey level of the printed white.
    pub white_level: f64,
    /// Mean grey level of the background.
    pub background_level: f64,
    /// Brightness change across the image diagonal, grey levels (top left darker).
    pub background_gradient: f64,
    /// Standard deviation of the smooth background texture, grey levels (blobs of
    /// about 40 px at 1080p).
    pub background_texture: f64,
    /// Seed of the background texture.
    pub background_seed: u64,
    /// Exposure gain applied to the whole scene before noise (1: as the levels say).
    pub exposure: f64,
    /// Gaussian blur, pixels (0: none).
    pub blur_sigma_px: f64,
    /// Gaussian grey noise, grey levels (0: none).
    pub noise_sigma: f64,
    /// Seed of the noise; [`SimCamera`] adds the frame index.
    pub noise_seed: u64,
    /// Faces with a printed corner nearer than this (along the optical axis) are
    /// skipped, metres.
    pub near_plane_m: f64,
}

impl Default for RenderConfig {
    /// 1920×1080, 4× supersampling, a 1.25× printed square, blur σ 0.5 px, noise σ 2.
    fn default() -> Self {
        RenderConfig {
            width_px: 1920,
            height_px: 1080,
            supersampling: 4,
            print_scale: 1.25,
            black_level: 25.0,
            white_level: 230.0,
            background_level: 110.0,
            background_gradient: 30.0,
            background_texture: 6.0,
            background_seed: 1,
            exposure: 1.0,
            blur_sigma_px: 0.5,
            noise_sigma: 2.0,
            noise_seed: 0,
            near_plane_m: 0.05,
        }
    }
}

impl RenderConfig {
    fn check(&self) -> Result<(), VisionError> {
        let bad = |what: String| Err(VisionError::InvalidConfig(what));
        if self.width_px == 0 || self.height_px == 0 || self.width_px > 16384 {
            return bad(format!(
                "image size {}×{} is not renderable",
                self.width_px, self.height_px
            ));
        }
        if !(1..=8).contains(&self.supersampling) {
            return bad(format!(
                "supersampling must be 1 to 8, got {}",
                self.supersampling
            ));
        }
        if !(self.print_scale >= 1.0 && self.print_scale <= 4.0) {
            return bad(format!(
                "print scale must be 1 to 4, got {}",
                self.print_scale
            ));
        }
        let finite = [
            self.black_level,
            self.white_level,
            self.background_level,
            self.background_gradient,
            self.background_texture,
            self.exposure,
            self.blur_sigma_px,
            self.noise_sigma,
            self.near_plane_m,
        ];
        if finite.iter().any(|v| !v.is_finite())
            || self.exposure < 0.0
            || self.blur_sigma_px < 0.0
            || self.noise_sigma < 0.0
            || self.background_texture < 0.0
            || self.near_plane_m <= 0.0
        {
            return bad(format!(
                "non-finite or negative render parameter in {self:?}"
            ));
        }
        Ok(())
    }
}

/// Renders the grey 8-bit (`CV_8UC1`) frame that a camera at `world_from_camera`
/// (optical axes) with pinhole `intrinsics` sees of every face in `db`.
///
/// Fails on an unknown dictionary name, a face id outside the dictionary, a bad
/// configuration, or an OpenCV error.
pub fn render_frame(
    db: &MarkerDb,
    world_from_camera: &Pose3,
    intrinsics: &Intrinsics,
    cfg: &RenderConfig,
) -> Result<Mat, VisionError> {
    cfg.check()?;
    if !(db.marker_length_m > 0.0 && db.marker_length_m.is_finite()) {
        return Err(VisionError::InvalidConfig(format!(
            "marker length must be positive, got {} m",
            db.marker_length_m
        )));
    }
    let dictionary: Dictionary = db.dictionary.parse()?;
    let dict = dictionary.load()?;
    let mut frame = background(cfg)?;
    for (_, camera_from_face, aruco_id) in visible_faces(db, world_from_camera, cfg) {
        draw_face(
            &mut frame,
            &dict,
            aruco_id,
            &camera_from_face,
            db.marker_length_m,
            intrinsics,
            cfg,
        )?;
    }
    finish(frame, cfg)
}

/// The faces to draw, far to near: `(distance m, camera_from_face, aruco id)`.
fn visible_faces(
    db: &MarkerDb,
    world_from_camera: &Pose3,
    cfg: &RenderConfig,
) -> Vec<(f64, Pose3, u32)> {
    let camera_from_world = world_from_camera.inverse();
    let eye = world_from_camera.translation.vector;
    let h = 0.5 * db.marker_length_m * cfg.print_scale;
    let mut faces: Vec<(f64, Pose3, u32)> = db
        .cuboids
        .iter()
        .flat_map(|c: &Cuboid| c.faces.iter().map(move |f: &Face| (c, f)))
        .filter_map(|(c, f)| {
            let world_from_face = world_from_face(c, f);
            let normal = world_from_face.rotation * Vector3::z();
            let to_face = world_from_face.translation.vector - eye;
            if normal.dot(&to_face) >= 0.0 {
                return None;
            }
            let camera_from_face = camera_from_world * world_from_face;
            let in_front = [[-h, h], [h, h], [h, -h], [-h, -h]]
                .iter()
                .all(|p| (camera_from_face * Point3::new(p[0], p[1], 0.0)).z >= cfg.near_plane_m);
            in_front.then_some((to_face.norm(), camera_from_face, f.aruco_id))
        })
        .collect();
    faces.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.2.cmp(&b.2)));
    faces
}

/// The low-resolution background, `CV_32FC1`.
fn background(cfg: &RenderConfig) -> Result<Mat, VisionError> {
    let (w, h) = (cfg.width_px as i32, cfg.height_px as i32);
    // A coarse random grid (one cell per 40 px), smoothly interpolated up.
    let (gw, gh) = ((w / 40).max(2), (h / 40).max(2));
    let mut grid = Mat::new_rows_cols_with_default(gh, gw, core::CV_32FC1, Scalar::all(0.0))
        .map_err(cv("rendering the background"))?;
    if cfg.background_texture > 0.0 {
        let mut rng = core::RNG::new(cfg.background_seed).map_err(cv("seeding the background"))?;
        rng.fill(
            &mut grid,
            core::RNG_NORMAL,
            &Scalar::all(0.0),
            &Scalar::all(cfg.background_texture),
            false,
        )
        .map_err(cv("rendering the background"))?;
    }
    for r in 0..gh {
        for c in 0..gw {
            let along = 0.5 * (f64::from(c) / f64::from(gw - 1) + f64::from(r) / f64::from(gh - 1));
            let v = grid
                .at_2d_mut::<f32>(r, c)
                .map_err(cv("rendering the background"))?;
            *v += (cfg.background_level + cfg.background_gradient * (along - 0.5)) as f32;
        }
    }
    let mut out = Mat::default();
    imgproc::resize(
        &grid,
        &mut out,
        Size::new(w, h),
        0.0,
        0.0,
        imgproc::INTER_CUBIC,
    )
    .map_err(cv("rendering the background"))?;
    Ok(out)
}

/// Draws one face into the `CV_32FC1` frame through a supersampled patch.
fn draw_face(
    frame: &mut Mat,
    dict: &core::Ptr<aruco::Dictionary>,
    aruco_id: u32,
    camera_from_face: &Pose3,
    marker_length_m: f64,
    intrinsics: &Intrinsics,
    cfg: &RenderConfig,
) -> Result<(), VisionError> {
    let k = intrinsics.camera_matrix;
    let (fx, fy, cx, cy) = (k[(0, 0)], k[(1, 1)], k[(0, 2)], k[(1, 2)]);
    let project = |x: f64, y: f64| {
        let q = camera_from_face * Point3::new(x, y, 0.0);
        [fx * q.x / q.z + cx, fy * q.y / q.z + cy]
    };
    let ss = cfg.supersampling as i32;
    let ssf = f64::from(ss);
    let h = 0.5 * marker_length_m;
    let hp = h * cfg.print_scale;
    // The patch: the printed square's bounding box plus a pixel, inside the frame.
    let printed = [[-hp, hp], [hp, hp], [hp, -hp], [-hp, -hp]].map(|p| project(p[0], p[1]));
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for p in &printed {
        x0 = x0.min(p[0]);
        y0 = y0.min(p[1]);
        x1 = x1.max(p[0]);
        y1 = y1.max(p[1]);
    }
    let (w, hgt) = (frame.cols(), frame.rows());
    let clip = |v: f64, hi: i32| v.clamp(0.0, f64::from(hi)) as i32;
    let (px0, py0) = (clip(x0.floor() - 1.0, w), clip(y0.floor() - 1.0, hgt));
    let (px1, py1) = (clip(x1.ceil() + 2.0, w), clip(y1.ceil() + 2.0, hgt));
    if px1 <= px0 || py1 <= py0 {
        return Ok(());
    }
    let rect = Rect::new(px0, py0, px1 - px0, py1 - py0);

    // Texture: about one texel per supersampled pixel, a whole number of texels per
    // bit cell.
    let black = [[-h, h], [h, h], [h, -h], [-h, -h]].map(|p| project(p[0], p[1]));
    let longest = (0..4)
        .map(|i| {
            let (a, b) = (black[i], black[(i + 1) % 4]);
            (a[0] - b[0]).hypot(a[1] - b[1])
        })
        .fold(0.0, f64::max)
        * ssf;
    let cells = dict.marker_size() + 2;
    let per_cell = ((longest / f64::from(cells)).ceil() as i32).clamp(2, 400);
    let n = cells * per_cell;
    let margin = (f64::from(n) * (cfg.print_scale - 1.0) / 2.0).round() as i32;
    let id = i32::try_from(aruco_id)
        .map_err(|_| VisionError::InvalidConfig(format!("marker id {aruco_id} is too large")))?;
    let mut marker = Mat::default();
    aruco::draw_marker(dict, id, n, &mut marker, 1).map_err(cv("drawing a marker"))?;
    let mut printed_u8 = Mat::default();
    core::copy_make_border(
        &marker,
        &mut printed_u8,
        margin,
        margin,
        margin,
        margin,
        core::BORDER_CONSTANT,
        Scalar::all(255.0),
    )
    .map_err(cv("drawing the quiet zone"))?;
    let mut texture = Mat::default();
    printed_u8
        .convert_to(
            &mut texture,
            core::CV_32F,
            (cfg.white_level - cfg.black_level) / 255.0,
            cfg.black_level,
        )
        .map_err(cv("drawing a marker"))?;

    // H = T · K_hi · [r1 r2 t] · A: texel centres → face metres → supersampled patch.
    let k_hi = Matrix3::new(
        fx * ssf,
        k[(0, 1)] * ssf,
        ssf * (cx + 0.5) - 0.5 - ssf * f64::from(px0),
        0.0,
        fy * ssf,
        ssf * (cy + 0.5) - 0.5 - ssf * f64::from(py0),
        0.0,
        0.0,
        1.0,
    );
    let r = camera_from_face.rotation.to_rotation_matrix();
    let rt = Matrix3::from_columns(&[
        r.matrix().column(0).into(),
        r.matrix().column(1).into(),
        camera_from_face.translation.vector,
    ]);
    let s = marker_length_m / f64::from(n);
    let o = f64::from(margin) - 0.5;
    let a = Matrix3::new(s, 0.0, -o * s - h, 0.0, -s, o * s + h, 0.0, 0.0, 1.0);
    let hom = k_hi * rt * a;
    let rows: Vec<[f64; 3]> = (0..3)
        .map(|i| [hom[(i, 0)], hom[(i, 1)], hom[(i, 2)]])
        .collect();
    let h_mat = Mat::from_slice_2d(&rows).map_err(cv("building the homography"))?;

    let mut hi = Mat::default();
    // Exact ×ss replication: area averaging gives back the untouched pixels unchanged.
    imgproc::resize(
        &Mat::roi(frame, rect).map_err(cv("cropping the face patch"))?,
        &mut hi,
        Size::new(rect.width * ss, rect.height * ss),
        0.0,
        0.0,
        imgproc::INTER_NEAREST,
    )
    .map_err(cv("supersampling the face patch"))?;
    let size = hi.size().map_err(cv("supersampling the face patch"))?;
    imgproc::warp_perspective(
        &texture,
        &mut hi,
        &h_mat,
        size,
        imgproc::INTER_LINEAR,
        core::BORDER_TRANSPARENT,
        Scalar::all(0.0),
    )
    .map_err(cv("warping a face"))?;
    let mut lo = Mat::default();
    imgproc::resize(
        &hi,
        &mut lo,
        Size::new(rect.width, rect.height),
        0.0,
        0.0,
        imgproc::INTER_AREA,
    )
    .map_err(cv("downscaling the face patch"))?;
    let mut dst = Mat::roi_mut(frame, rect).map_err(cv("cropping the face patch"))?;
    lo.copy_to(&mut dst).map_err(cv("pasting the face patch"))?;
    Ok(())
}

/// A chessboard or a ChArUco board (`board`'s squares, one white square around them) as
/// a pinhole camera without distortion sees it from `camera_from_board` (OpenCV axes; the
/// board's frame has its first inner corner at the origin, x along a row, y down the
/// columns, z into the board), on a mid-grey background: 4× supersampled and
/// area-averaged, blur σ 0.5 px, grey noise σ 1 — the calibration images of a known
/// camera (`vision::calibrate`). A ChArUco board is drawn by OpenCV
/// (`CharucoBoard::draw`), so its markers are the ones the detector knows.
pub fn render_chessboard(
    board: &crate::vision::calibrate::Board,
    camera_from_board: &Pose3,
    intrinsics: &Intrinsics,
    width_px: u32,
    height_px: u32,
) -> Result<Mat, VisionError> {
    const SS: i32 = 4;
    let (cols, rows) = (board.cols as i32 + 1, board.rows as i32 + 1);
    // A ChArUco board's markers need finer texels than plain squares.
    #[allow(non_snake_case)]
    let PX: i32 = if board.charuco.is_some() { 96 } else { 32 };
    let texture = match board.charuco_board()? {
        Some(mut cb) => {
            let mut drawn = Mat::default();
            cb.draw(
                Size::new((cols + 2) * PX, (rows + 2) * PX),
                &mut drawn,
                PX,
                1,
            )
            .map_err(cv("drawing the ChArUco board"))?;
            // Paper and ink as the chessboard's: 235 and 20 of 255.
            let mut t = Mat::default();
            drawn
                .convert_to(&mut t, core::CV_8UC1, 215.0 / 255.0, 20.0)
                .map_err(cv("drawing the ChArUco board"))?;
            t
        }
        None => {
            let mut texture = Mat::new_rows_cols_with_default(
                (rows + 2) * PX,
                (cols + 2) * PX,
                core::CV_8UC1,
                Scalar::all(235.0),
            )
            .map_err(cv("drawing the board"))?;
            for j in 0..rows {
                for i in 0..cols {
                    if (i + j) % 2 == 0 {
                        let r = Rect::new((i + 1) * PX, (j + 1) * PX, PX, PX);
                        imgproc::rectangle(
                            &mut texture,
                            r,
                            Scalar::all(20.0),
                            -1,
                            imgproc::LINE_8,
                            0,
                        )
                        .map_err(cv("drawing the board"))?;
                    }
                }
            }
            texture
        }
    };
    let k = intrinsics.camera_matrix;
    let ssf = f64::from(SS);
    let k_ss = Matrix3::new(
        ssf * k[(0, 0)],
        0.0,
        ssf * k[(0, 2)] + (ssf - 1.0) / 2.0,
        0.0,
        ssf * k[(1, 1)],
        ssf * k[(1, 2)] + (ssf - 1.0) / 2.0,
        0.0,
        0.0,
        1.0,
    );
    let r = camera_from_board.rotation.to_rotation_matrix();
    let t = camera_from_board.translation.vector;
    let rt = Matrix3::from_columns(&[
        r.matrix().column(0).into_owned(),
        r.matrix().column(1).into_owned(),
        t,
    ]);
    // Texel centres at integers; the first inner corner at 2 squares in, less half a
    // texel.
    let s = board.square_m / f64::from(PX);
    let o = (0.5 - 2.0 * f64::from(PX)) * s;
    let a = Matrix3::new(s, 0.0, o, 0.0, s, o, 0.0, 0.0, 1.0);
    let hom = k_ss * rt * a;
    let rows_h: Vec<[f64; 3]> = (0..3)
        .map(|i| [hom[(i, 0)], hom[(i, 1)], hom[(i, 2)]])
        .collect();
    let h_mat = Mat::from_slice_2d(&rows_h).map_err(cv("building the homography"))?;
    let (w, h) = (width_px as i32, height_px as i32);
    let mut hi = Mat::default();
    imgproc::warp_perspective(
        &texture,
        &mut hi,
        &h_mat,
        Size::new(w * SS, h * SS),
        imgproc::INTER_LINEAR,
        core::BORDER_CONSTANT,
        Scalar::all(110.0),
    )
    .map_err(cv("warping the board"))?;
    let mut lo = Mat::default();
    imgproc::resize(&hi, &mut lo, Size::new(w, h), 0.0, 0.0, imgproc::INTER_AREA)
        .map_err(cv("downscaling the board"))?;
    finish(
        lo,
        &RenderConfig {
            width_px,
            height_px,
            noise_sigma: 1.0,
            ..RenderConfig::default()
        },
    )
}

/// Exposure, blur, noise and conversion to 8 bits.
fn finish(frame: Mat, cfg: &RenderConfig) -> Result<Mat, VisionError> {
    let mut img = Mat::default();
    frame
        .convert_to(&mut img, core::CV_32F, cfg.exposure, 0.0)
        .map_err(cv("applying the exposure"))?;
    if cfg.blur_sigma_px > 0.0 {
        let mut blurred = Mat::default();
        imgproc::gaussian_blur(
            &img,
            &mut blurred,
            Size::new(0, 0),
            cfg.blur_sigma_px,
            cfg.blur_sigma_px,
            core::BORDER_REPLICATE,
        )
        .map_err(cv("blurring"))?;
        img = blurred;
    }
    if cfg.noise_sigma > 0.0 {
        let mut noise = Mat::new_rows_cols_with_default(
            img.rows(),
            img.cols(),
            core::CV_32FC1,
            Scalar::all(0.0),
        )
        .map_err(cv("adding noise"))?;
        let mut rng = core::RNG::new(cfg.noise_seed).map_err(cv("seeding the noise"))?;
        rng.fill(
            &mut noise,
            core::RNG_NORMAL,
            &Scalar::all(0.0),
            &Scalar::all(cfg.noise_sigma),
            false,
        )
        .map_err(cv("adding noise"))?;
        let mut noisy = Mat::default();
        core::add(&img, &noise, &mut noisy, &core::no_array(), -1).map_err(cv("adding noise"))?;
        img = noisy;
    }
    let mut out = Mat::default();
    img.convert_to(&mut out, core::CV_8U, 1.0, 0.0)
        .map_err(cv("converting to 8 bits"))?;
    Ok(out)
}

/// The turret's current pan and tilt, radians, shared with whoever moves it.
pub type SharedPanTilt = Arc<Mutex<(f64, f64)>>;

/// A [`Camera`] that renders the simulated world from the body's true pose.
///
/// The camera is `world_from_base · base_from_camera(rig, pan, tilt)`, with the base
/// on the floor at the body's true pose and the pan and tilt read from the shared
/// handle at each grab. Frames are stamped with the body's sim time; frame `i` uses
/// noise seed `noise_seed + i`.
pub struct SimCamera {
    context: SimContext,
    rig: RigGeometry,
    pan_tilt: SharedPanTilt,
    intrinsics: Intrinsics,
    config: RenderConfig,
    index: u64,
    /// When no frame comes, `[start_s, end_s]` on the body's clock.
    stalls: Vec<[f64; 2]>,
}

impl SimCamera {
    /// A camera on `rig`, turned by `pan_tilt`, seeing `context`'s world.
    pub fn new(
        context: SimContext,
        rig: RigGeometry,
        pan_tilt: SharedPanTilt,
        intrinsics: Intrinsics,
        config: RenderConfig,
    ) -> Self {
        SimCamera {
            context,
            rig,
            pan_tilt,
            intrinsics,
            config,
            index: 0,
            stalls: Vec::new(),
        }
    }

    /// The camera of a [`SimCameraConfig`](crate::camera::SimCameraConfig): a pinhole
    /// of its size and focal length, the default rendering with its noise and blur.
    pub fn from_config(
        context: SimContext,
        rig: RigGeometry,
        pan_tilt: SharedPanTilt,
        config: &crate::camera::SimCameraConfig,
    ) -> Result<Self, CameraError> {
        config.validate()?;
        let [fx, fy, cx, cy] = config.pinhole();
        let render = RenderConfig {
            width_px: config.width_px,
            height_px: config.height_px,
            noise_sigma: config.noise_sigma,
            blur_sigma_px: config.blur_sigma_px,
            noise_seed: config.seed,
            ..RenderConfig::default()
        };
        render.check().map_err(|e| CameraError::InvalidConfig {
            reason: e.to_string(),
        })?;
        let mut camera = Self::new(
            context,
            rig,
            pan_tilt,
            Intrinsics::pinhole(fx, fy, cx, cy),
            render,
        );
        camera.stalls.clone_from(&config.stalls);
        Ok(camera)
    }

    /// The handle its pan and tilt are read from at each grab.
    pub fn pan_tilt(&self) -> SharedPanTilt {
        Arc::clone(&self.pan_tilt)
    }

    /// The intrinsics frames are rendered with (give them to the detector).
    pub fn intrinsics(&self) -> &Intrinsics {
        &self.intrinsics
    }

    /// The camera's true pose now (optical axes).
    pub fn world_from_camera(&self) -> Pose3 {
        let (pan, tilt) = *self.pan_tilt.lock().unwrap_or_else(PoisonError::into_inner);
        let world_from_base = lift(&self.context.body.true_pose(), 0.0);
        world_from_base * base_from_camera(&self.rig, pan, tilt)
    }
}

impl Camera for SimCamera {
    fn name(&self) -> &str {
        "sim camera"
    }

    fn grab(&mut self) -> Result<Frame, CameraError> {
        let stamp_s = self.context.body.get().stamp_s;
        if let Some([start_s, _]) = self
            .stalls
            .iter()
            .find(|[a, b]| (*a..*b).contains(&stamp_s))
        {
            return Err(CameraError::Stalled {
                waited_s: stamp_s - start_s,
                camera: self.name().to_string(),
            });
        }
        let world_from_camera = self.world_from_camera();
        let mut config = self.config.clone();
        config.noise_seed = config.noise_seed.wrapping_add(self.index);
        let image = render_frame(
            &self.context.world.markers,
            &world_from_camera,
            &self.intrinsics,
            &config,
        )
        .and_then(crate::camera::Image::from_mat)
        .map_err(|e| CameraError::Failed {
            camera: self.name().to_string(),
            source: Arc::new(e),
        })?;
        let index = self.index;
        self.index += 1;
        Ok(Frame {
            image,
            stamp_s,
            index,
        })
    }
}

/// The corners of a face's black square in the image, ArUco order (the marker's top
/// left, top right, bottom right, bottom left), pixels; the pinhole model without
/// distortion.
pub fn project_face_corners(
    camera_from_face: &Pose3,
    marker_length_m: f64,
    intrinsics: &Intrinsics,
) -> [[f64; 2]; 4] {
    let k = intrinsics.camera_matrix;
    let h = 0.5 * marker_length_m;
    [[-h, h], [h, h], [h, -h], [-h, -h]].map(|p| {
        let q = camera_from_face * Point3::new(p[0], p[1], 0.0);
        [
            k[(0, 0)] * q.x / q.z + k[(0, 1)] * q.y / q.z + k[(0, 2)],
            k[(1, 1)] * q.y / q.z + k[(1, 2)],
        ]
    })
}

/// What [`accuracy_table`] measures.
///
/// One face, hung at 2.5 m, is seen from `distance` metres (camera to face centre)
/// with the camera looking straight at its centre; the face is yawed by `angle` about
/// the vertical away from facing the camera. Each cell renders `draws` frames that
/// differ only in the noise seed.
#[derive(Clone, Debug, PartialEq)]
pub struct AccuracyConfig {
    /// Camera-to-face-centre distances, metres.
    pub distances_m: Vec<f64>,
    /// Face yaws relative to the line of sight, degrees.
    pub angles_deg: Vec<f64>,
    /// Noise draws per cell.
    pub draws: u32,
    /// How far the camera is below the face centre, metres (0: level, as in the
    /// notes' tables; about 0.8 for a helmet under a cuboid at 2.5 m). Cells nearer
    /// than this are skipped.
    pub camera_below_m: f64,
    /// Side of the black square, metres.
    pub marker_length_m: f64,
    /// The dictionary, OpenCV's name.
    pub dictionary: String,
    /// The marker drawn.
    pub aruco_id: u32,
    /// The corner refinement of the detector under test.
    pub refinement: Refinement,
    /// The camera.
    pub intrinsics: Intrinsics,
    /// How frames are rendered (the noise seed of draw `i` is `noise_seed + i`).
    pub render: RenderConfig,
}

impl Default for AccuracyConfig {
    /// The table: a 20 cm DICT_4X4_50 marker at 1920×1080 (fx = fy = 1400),
    /// 1, 2, 3, 4.25, 6 and 8 m, 0°, 30° and 55°, 10 draws, level camera, adaptive
    /// refinement.
    fn default() -> Self {
        AccuracyConfig {
            distances_m: vec![1.0, 2.0, 3.0, 4.25, 6.0, 8.0],
            angles_deg: vec![0.0, 30.0, 55.0],
            draws: 10,
            camera_below_m: 0.0,
            marker_length_m: 0.20,
            dictionary: "DICT_4X4_50".into(),
            aruco_id: 7,
            refinement: Refinement::Adaptive,
            intrinsics: Intrinsics::pinhole(1400.0, 1400.0, 959.5, 539.5),
            render: RenderConfig::default(),
        }
    }
}

/// One cell of the accuracy table, with every draw's errors (for the detected draws)
/// so that other estimators can be compared on the same frames later.
#[derive(Clone, Debug, PartialEq)]
pub struct AccuracyCell {
    /// Camera to face centre, metres.
    pub distance_m: f64,
    /// Face yaw relative to the line of sight, degrees.
    pub angle_deg: f64,
    /// Frames rendered.
    pub draws: u32,
    /// The true shortest edge of the black square in the image, pixels.
    pub side_px: f64,
    /// The true `camera_from_face`.
    pub truth: Pose3,
    /// The true `world_from_camera`.
    pub world_from_camera: Pose3,
    /// Per detected draw: the detector's `camera_from_face` (lowest reprojection
    /// error).
    pub estimates: Vec<Pose3>,
    /// Per detected draw: translation error, metres.
    pub translation_errors_m: Vec<f64>,
    /// Per detected draw: heading error, radians: the yaw of the face normal in the
    /// floor plane (what localization uses), estimate minus truth, in (−π, π].
    pub heading_errors_rad: Vec<f64>,
    /// Per detected draw: the whole rotation error, radians.
    pub rotation_errors_rad: Vec<f64>,
    /// Per detected draw: RMS distance of the detected corners from the true ones,
    /// pixels.
    pub corner_errors_px: Vec<f64>,
    /// Per detected draw: the error of the camera's position on the floor recovered
    /// from the face (`world_from_face · estimate⁻¹`), metres — what localization
    /// suffers: it includes the rotation error times the distance.
    pub position_errors_m: Vec<f64>,
    /// Per detected draw: the same after the tracker's Kalman filter
    /// ([`crate::tracker::filter::PoseFilter`]) fused the draws so far, fed at 15 Hz as a
    /// standing wearer would see them, metres.
    pub filtered_position_errors_m: Vec<f64>,
}

impl AccuracyCell {
    /// Detected draws over draws.
    pub fn detection_rate(&self) -> f64 {
        if self.draws == 0 {
            return 0.0;
        }
        self.translation_errors_m.len() as f64 / f64::from(self.draws)
    }
}

/// Mean of the values (NaN for none).
pub fn mean(values: &[f64]) -> f64 {
    values.iter().sum::<f64>() / values.len() as f64
}

/// Root mean square of the values (NaN for none).
pub fn rmse(values: &[f64]) -> f64 {
    (values.iter().map(|v| v * v).sum::<f64>() / values.len() as f64).sqrt()
}

/// A camera at `eye` looking at `target` with its image rows level (x right, y down, z
/// along the view; not straight up or down).
pub fn looking_at(eye: &Point3<f64>, target: &Point3<f64>) -> Pose3 {
    let z = (target - eye).normalize();
    let x = z.cross(&Vector3::z()).normalize();
    let y = z.cross(&x);
    let rotation = nalgebra::Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Pose3::from_parts(
        nalgebra::Translation3::from(eye.coords),
        nalgebra::UnitQuaternion::from_rotation_matrix(&rotation),
    )
}

/// A scene of faces turned to the camera, for the detector's tests and benches: one
/// 20 cm face per cuboid `(id, x, y)` (id and ArUco id alike), `x` metres ahead and `y`
/// to the left of a camera at the origin, all at `height_m`, the camera looking along
/// world +x at that height (`DICT_4X4_50`); the database and the camera's pose.
pub fn facing_scene(cuboids: &[(u32, f64, f64)], height_m: f64) -> (MarkerDb, Pose3) {
    let db = MarkerDb {
        dictionary: "DICT_4X4_50".into(),
        marker_length_m: 0.20,
        cuboids: cuboids
            .iter()
            .map(|&(id, x, y)| Cuboid {
                id,
                position: Point3::new(x, y, height_m),
                half_depth_m: 0.125,
                faces: vec![Face {
                    aruco_id: id,
                    normal_yaw_rad: std::f64::consts::PI,
                }],
            })
            .collect(),
        id_reuse_separation_m: None,
    };
    let eye = Point3::new(0.0, 0.0, height_m);
    (db, looking_at(&eye, &Point3::new(1.0, 0.0, height_m)))
}

/// The scene of one cell: the database (one cuboid, one face) and the camera pose.
fn accuracy_scene(cfg: &AccuracyConfig, distance_m: f64, angle_deg: f64) -> (MarkerDb, Pose3) {
    let half_depth_m = 0.125;
    let cuboid = Cuboid {
        id: 1,
        position: Point3::new(0.0, 0.0, 2.5),
        half_depth_m,
        faces: vec![Face {
            aruco_id: cfg.aruco_id,
            normal_yaw_rad: angle_deg.to_radians(),
        }],
    };
    let centre = world_from_face(&cuboid, &cuboid.faces[0])
        .translation
        .vector;
    let below = cfg.camera_below_m.clamp(-distance_m, distance_m);
    let along = (distance_m * distance_m - below * below).sqrt();
    let eye = centre + Vector3::new(along, 0.0, -below);
    let world_from_camera = looking_at(&Point3::from(eye), &Point3::from(centre));
    let db = MarkerDb {
        id_reuse_separation_m: None,
        dictionary: cfg.dictionary.clone(),
        marker_length_m: cfg.marker_length_m,
        cuboids: vec![cuboid],
    };
    (db, world_from_camera)
}

/// The yaw of a face's normal in the floor plane, seen through `world_from_camera`.
fn normal_yaw(world_from_camera: &Pose3, camera_from_face: &Pose3) -> f64 {
    let n = (world_from_camera * camera_from_face).rotation * Vector3::z();
    n.y.atan2(n.x)
}

/// Renders and detects every cell of the table (distance-major), returning every
/// draw's errors. Cells whose distance is less than the camera's drop are skipped.
pub fn accuracy_table(cfg: &AccuracyConfig) -> Result<Vec<AccuracyCell>, VisionError> {
    let dictionary: Dictionary = cfg.dictionary.parse()?;
    let mut det_cfg = DetectorConfig::new(dictionary, cfg.marker_length_m);
    det_cfg.refinement = cfg.refinement;
    let mut detector = Detector::new(det_cfg, &cfg.intrinsics)?;
    let mut cells = Vec::new();
    for &distance_m in &cfg.distances_m {
        if distance_m <= cfg.camera_below_m.abs() {
            continue;
        }
        for &angle_deg in &cfg.angles_deg {
            let (db, world_from_camera) = accuracy_scene(cfg, distance_m, angle_deg);
            let Some((cuboid, face)) = db
                .cuboids
                .first()
                .and_then(|c| c.faces.first().map(|f| (c, f)))
            else {
                continue;
            };
            let truth = world_from_camera.inverse() * world_from_face(cuboid, face);
            let true_corners = project_face_corners(&truth, cfg.marker_length_m, &cfg.intrinsics);
            let side_px = (0..4)
                .map(|i| {
                    let (a, b) = (true_corners[i], true_corners[(i + 1) % 4]);
                    (a[0] - b[0]).hypot(a[1] - b[1])
                })
                .fold(f64::INFINITY, f64::min);
            let true_yaw = normal_yaw(&world_from_camera, &truth);
            let mut cell = AccuracyCell {
                distance_m,
                angle_deg,
                draws: cfg.draws,
                side_px,
                truth,
                world_from_camera,
                estimates: Vec::new(),
                translation_errors_m: Vec::new(),
                heading_errors_rad: Vec::new(),
                rotation_errors_rad: Vec::new(),
                corner_errors_px: Vec::new(),
                position_errors_m: Vec::new(),
                filtered_position_errors_m: Vec::new(),
            };
            let wff = world_from_camera * truth;
            let floor = |p: &Pose3| {
                let x = p.rotation * Vector3::z();
                waymark_maps::pose::pose2(p.translation.x, p.translation.y, x.y.atan2(x.x))
            };
            let true_floor = floor(&world_from_camera);
            let mut filter: Option<crate::tracker::filter::PoseFilter> = None;
            for draw in 0..cfg.draws {
                let mut render = cfg.render.clone();
                render.noise_seed = render.noise_seed.wrapping_add(u64::from(draw));
                let image = render_frame(&db, &world_from_camera, &cfg.intrinsics, &render)?;
                detector.reset_roi();
                let found = detector.detect(&image)?;
                let Some(d) = found.iter().find(|d| d.aruco_id == cfg.aruco_id) else {
                    continue;
                };
                let est = d.camera_from_face;
                cell.estimates.push(est);
                cell.translation_errors_m
                    .push((est.translation.vector - truth.translation.vector).norm());
                cell.heading_errors_rad.push(waymark_maps::angle::normalize(
                    normal_yaw(&world_from_camera, &est) - true_yaw,
                ));
                cell.rotation_errors_rad
                    .push(est.rotation.angle_to(&truth.rotation));
                let sq: f64 = d
                    .corners
                    .iter()
                    .zip(&true_corners)
                    .map(|(c, t)| (c[0] - t[0]).powi(2) + (c[1] - t[1]).powi(2))
                    .sum();
                cell.corner_errors_px.push((sq / 4.0).sqrt());
                let seen = floor(&(wff * est.inverse()));
                let err = |p: &waymark_maps::pose::Pose2| {
                    (p.translation.vector - true_floor.translation.vector).norm()
                };
                cell.position_errors_m.push(err(&seen));
                let stamp_s = f64::from(draw) / 15.0;
                match filter.as_mut() {
                    Some(f) => {
                        f.update(&seen, distance_m, stamp_s);
                    }
                    None => {
                        filter = Some(crate::tracker::filter::PoseFilter::new(
                            crate::tracker::filter::FilterConfig::default(),
                            &seen,
                            distance_m,
                            stamp_s,
                        ));
                    }
                }
                if let Some(f) = &filter {
                    cell.filtered_position_errors_m.push(err(&f.pose()));
                }
            }
            cells.push(cell);
        }
    }
    Ok(cells)
}

/// The detectability model's calibration poses
/// ([`waymark_maps::placement::detection`]): the accuracy table of `cfg` rendered and
/// detected, each cell turned into the model's geometry (incidence cosine and
/// foreshortened side in pixels under `model`'s focal length, with the camera
/// `cfg.camera_below_m` below the face) and the detector's rate.
pub fn detection_samples(
    cfg: &AccuracyConfig,
    model: &Detection,
) -> Result<Vec<DetectionSample>, VisionError> {
    let cells = accuracy_table(cfg)?;
    Ok(cells
        .iter()
        .map(|c| {
            let below = cfg.camera_below_m.clamp(-c.distance_m, c.distance_m);
            let along = (c.distance_m * c.distance_m - below * below).sqrt();
            let cos = along * c.angle_deg.to_radians().cos() / c.distance_m;
            DetectionSample {
                cos_incidence: cos,
                side_px: model.focal_length_px * cfg.marker_length_m * cos / c.distance_m,
                detection_rate: c.detection_rate(),
            }
        })
        .collect())
}

/// The poses the detectability model is fitted on and the poses it is checked on, never
/// the same: fitted with the camera 0.75 m below the face (a 1.75 m helmet under faces
/// at 2.5 m) at whole-ten yaws and one set of distances; checked 0.5 m and 1.0 m below, at
/// yaws and distances in between, with other noise. `draws` frames per pose.
pub fn detection_calibration_sets(draws: u32) -> (Vec<AccuracyConfig>, Vec<AccuracyConfig>) {
    let base = AccuracyConfig {
        draws,
        ..AccuracyConfig::default()
    };
    let tuning = vec![AccuracyConfig {
        distances_m: vec![
            1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 12.0, 14.0, 16.0,
        ],
        angles_deg: (0..=8).map(|i| 10.0 * f64::from(i)).collect(),
        camera_below_m: 0.75,
        ..base.clone()
    }];
    let render = RenderConfig {
        noise_seed: 1000,
        background_seed: 7,
        ..RenderConfig::default()
    };
    let held_out = [0.5, 1.0]
        .into_iter()
        .map(|below| AccuracyConfig {
            distances_m: vec![1.25, 2.5, 3.5, 4.5, 6.5, 8.5, 11.0, 13.0, 15.0],
            angles_deg: (0..9).map(|i| 5.0 + 10.0 * f64::from(i)).collect(),
            camera_below_m: below,
            aruco_id: 11,
            render: render.clone(),
            ..base.clone()
        })
        .collect();
    (tuning, held_out)
}

/// The table as Markdown: per cell the true side in pixels, the detection rate, the
/// translation error (cm) and the heading error (°) as mean and RMSE (heading: mean of
/// the absolute error, and the signed mean as bias), and the RMS corner error (px).
pub fn format_accuracy_table(cells: &[AccuracyCell]) -> String {
    let mut out = String::from(
        "| distance | angle | side px | detected | t mean cm | t RMSE cm | heading mean° | heading bias° | heading RMSE° | corner RMS px | position RMSE cm (raw) | position RMSE cm (filtered) |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for c in cells {
        let abs_heading: Vec<f64> = c.heading_errors_rad.iter().map(|e| e.abs()).collect();
        out.push_str(&format!(
            "| {:.2} m | {:.0}° | {:.1} | {}/{} | {:.2} | {:.2} | {:.2} | {:+.2} | {:.2} | {:.3} | {:.2} | {:.2} |\n",
            c.distance_m,
            c.angle_deg,
            c.side_px,
            c.translation_errors_m.len(),
            c.draws,
            100.0 * mean(&c.translation_errors_m),
            100.0 * rmse(&c.translation_errors_m),
            mean(&abs_heading).to_degrees(),
            mean(&c.heading_errors_rad).to_degrees(),
            rmse(&c.heading_errors_rad).to_degrees(),
            rmse(&c.corner_errors_px),
            100.0 * rmse(&c.position_errors_m),
            100.0 * rmse(&c.filtered_position_errors_m),
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::world::Body;
    use nalgebra::{Rotation3, Translation3, UnitQuaternion};
    use waymark_maps::pose::pose2;

    fn intrinsics() -> Intrinsics {
        Intrinsics::pinhole(1400.0, 1400.0, 959.5, 539.5)
    }

    /// The detectability model in use agrees with the real detector on poses its
    /// calibration never saw (other heights, yaws, distances and noise), and never
    /// claims a face the detector loses by more than a few poses at the boundary.
    #[test]
    fn detection_model_agrees_with_the_detector() {
        use waymark_maps::placement::detection::{Detection, agreement};
        let model = Detection::default();
        let (_, held_out) = detection_calibration_sets(2);
        let mut samples = Vec::new();
        for cfg in &held_out {
            samples.extend(detection_samples(cfg, &model).unwrap());
        }
        let a = agreement(&model, &samples);
        println!("held-out agreement {a:?} ({:.1} %)", 100.0 * a.rate());
        assert_eq!(a.samples, 2 * 9 * 9);
        assert!(a.rate() >= 0.9, "{a:?}");
        assert!(a.over_claims <= a.samples / 20, "{a:?}");
        // The paper's model (every face seen) is far off: the test can tell.
        let paper = agreement(&Detection::paper(), &samples);
        assert!(paper.rate() < 0.85, "{paper:?}");
    }

    fn one_face_db(position: Point3<f64>, yaw_rad: f64, id: u32) -> MarkerDb {
        MarkerDb {
            id_reuse_separation_m: None,
            dictionary: "DICT_4X4_50".into(),
            marker_length_m: 0.20,
            cuboids: vec![Cuboid {
                id: 1,
                position,
                half_depth_m: 0.125,
                faces: vec![Face {
                    aruco_id: id,
                    normal_yaw_rad: yaw_rad,
                }],
            }],
        }
    }

    /// A camera at `eye` looking at `target` (optical axes, no roll).
    fn look_at(eye: Vector3<f64>, target: Vector3<f64>) -> Pose3 {
        let z = (target - eye).normalize();
        let x = z.cross(&Vector3::z()).normalize();
        let y = z.cross(&x);
        let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
        Pose3::from_parts(
            Translation3::from(eye),
            UnitQuaternion::from_rotation_matrix(&r),
        )
    }

    fn detector() -> Detector {
        Detector::new(
            DetectorConfig::new(Dictionary::Dict4x4_50, 0.20),
            &intrinsics(),
        )
        .unwrap()
    }

    /// Renders the face of `db` seen from `world_from_camera`, detects it and checks
    /// corners and pose; returns (max corner error px, translation error m, rotation
    /// error ° of the nearer of the two IPPE solutions, of the best one).
    fn round_trip(db: &MarkerDb, world_from_camera: &Pose3) -> (f64, f64, f64, f64) {
        let img = render_frame(
            db,
            world_from_camera,
            &intrinsics(),
            &RenderConfig::default(),
        )
        .unwrap();
        assert_eq!(
            (img.cols(), img.rows(), img.typ()),
            (1920, 1080, core::CV_8UC1)
        );
        let c = &db.cuboids[0];
        let truth = world_from_camera.inverse() * world_from_face(c, &c.faces[0]);
        let found = detector().detect(&img).unwrap();
        assert_eq!(found.len(), 1, "{found:?}");
        let d = &found[0];
        assert_eq!(d.aruco_id, c.faces[0].aruco_id);
        let expected = project_face_corners(&truth, 0.20, &intrinsics());
        let corner = d
            .corners
            .iter()
            .zip(&expected)
            .map(|(a, b)| (a[0] - b[0]).hypot(a[1] - b[1]))
            .fold(0.0, f64::max);
        let dt = (d.camera_from_face.translation.vector - truth.translation.vector).norm();
        let best = d
            .camera_from_face
            .rotation
            .angle_to(&truth.rotation)
            .to_degrees();
        let nearest = d
            .solutions
            .iter()
            .map(|s| {
                s.camera_from_face
                    .rotation
                    .angle_to(&truth.rotation)
                    .to_degrees()
            })
            .fold(f64::INFINITY, f64::min);
        (corner, dt, nearest, best)
    }

    #[test]
    fn round_trip_at_2_m_30_degrees_off_centre() {
        let db = one_face_db(Point3::new(0.0, 0.0, 2.5), 30f64.to_radians(), 7);
        let centre = world_from_face(&db.cuboids[0], &db.cuboids[0].faces[0])
            .translation
            .vector;
        // 2 m in front along x, 0.8 m below, looking a little to the side of the face.
        let eye = centre + Vector3::new(1.83, 0.0, -0.8);
        let cam = look_at(eye, centre + Vector3::new(0.0, 0.3, 0.1));
        let (corner, dt, nearest, best) = round_trip(&db, &cam);
        println!(
            "2 m, 30°: corners {corner:.3} px, t {:.2} cm, rotation {best:.2}°",
            dt * 100.0
        );
        assert!(corner < 0.5, "corner off by {corner} px");
        assert!(dt < 0.02, "translation off by {dt} m");
        assert!(best < 2.0, "rotation off by {best}°");
        assert!(nearest <= best);
    }

    #[test]
    fn round_trip_at_2_m_face_on() {
        let db = one_face_db(Point3::new(0.0, 0.0, 2.5), 0.0, 3);
        let centre = world_from_face(&db.cuboids[0], &db.cuboids[0].faces[0])
            .translation
            .vector;
        let cam = look_at(centre + Vector3::new(2.0, 0.0, 0.0), centre);
        let (corner, dt, nearest, best) = round_trip(&db, &cam);
        println!(
            "2 m, face-on: corners {corner:.3} px, t {:.2} cm, rotation {best:.2}° (nearer solution {nearest:.2}°)",
            dt * 100.0
        );
        assert!(corner < 0.5, "corner off by {corner} px");
        assert!(dt < 0.02, "translation off by {dt} m");
        // Face-on, the two IPPE solutions are nearly equally good: one of them is right.
        assert!(nearest < 2.0, "rotation off by {nearest}°");
    }

    #[test]
    fn only_faces_turned_to_the_camera_are_drawn_and_nearer_ones_occlude() {
        // Cuboid 1 with four faces; cuboid 2 straight behind it, hidden.
        let cub = |id, x: f64, first: u32| Cuboid {
            id,
            position: Point3::new(x, 0.0, 2.5),
            half_depth_m: 0.125,
            faces: (0..4)
                .map(|i| Face {
                    aruco_id: first + i,
                    normal_yaw_rad: f64::from(i) * std::f64::consts::FRAC_PI_2,
                })
                .collect(),
        };
        let db = MarkerDb {
            id_reuse_separation_m: None,
            dictionary: "DICT_4X4_50".into(),
            marker_length_m: 0.20,
            cuboids: vec![cub(1, 0.0, 0), cub(2, -1.0, 10)],
        };
        // Looking along −x at cuboid 1 from 3 m: only its +x face (id 0) shows.
        let cam = look_at(Vector3::new(3.125, 0.0, 2.5), Vector3::new(0.0, 0.0, 2.5));
        let img = render_frame(&db, &cam, &intrinsics(), &RenderConfig::default()).unwrap();
        let ids: Vec<u32> = detector()
            .detect(&img)
            .unwrap()
            .iter()
            .map(|d| d.aruco_id)
            .collect();
        assert_eq!(ids, vec![0]);
        // Turned 45° about the vertical: faces 0 and 1 show, both obliquely.
        let cam = look_at(Vector3::new(2.5, 2.5, 2.5), Vector3::new(0.0, 0.0, 2.5));
        let img = render_frame(&db, &cam, &intrinsics(), &RenderConfig::default()).unwrap();
        let mut ids: Vec<u32> = detector()
            .detect(&img)
            .unwrap()
            .iter()
            .map(|d| d.aruco_id)
            .filter(|id| *id < 10)
            .collect();
        ids.sort();
        assert_eq!(ids, vec![0, 1]);
        // From behind the camera's back nothing is drawn: the frame is background only.
        let away = look_at(Vector3::new(3.125, 0.0, 2.5), Vector3::new(6.0, 0.0, 2.5));
        let img = render_frame(&db, &away, &intrinsics(), &RenderConfig::default()).unwrap();
        assert!(detector().detect(&img).unwrap().is_empty());
        // A face straddling the near plane is skipped, not drawn inside out.
        let inside = look_at(Vector3::new(0.2, 0.05, 2.5), Vector3::new(-3.0, 0.05, 2.5));
        assert!(render_frame(&db, &inside, &intrinsics(), &RenderConfig::default()).is_ok());
    }

    #[test]
    fn noise_is_seeded_and_the_background_is_mild() {
        let db = one_face_db(Point3::new(0.0, 0.0, 2.5), 0.0, 7);
        let cam = look_at(Vector3::new(3.0, 0.0, 2.5), Vector3::new(0.0, 0.0, 2.5));
        let cfg = RenderConfig::default();
        let a = render_frame(&db, &cam, &intrinsics(), &cfg).unwrap();
        let b = render_frame(&db, &cam, &intrinsics(), &cfg).unwrap();
        let mut other = cfg.clone();
        other.noise_seed = 5;
        let c = render_frame(&db, &cam, &intrinsics(), &other).unwrap();
        let diff = |x: &Mat, y: &Mat| core::norm2(x, y, core::NORM_L1, &core::no_array()).unwrap();
        assert_eq!(diff(&a, &b), 0.0);
        assert!(diff(&a, &c) > 0.0);
        let (mut lo, mut hi) = (0.0, 0.0);
        // The background around the corner of the frame stays near its level.
        let corner = Mat::roi(&a, Rect::new(0, 0, 400, 300)).unwrap();
        core::min_max_loc(
            &corner,
            Some(&mut lo),
            Some(&mut hi),
            None,
            None,
            &core::no_array(),
        )
        .unwrap();
        assert!(lo > 60.0 && hi < 160.0, "{lo}..{hi}");
        // Exposure scales the scene.
        let mut dark = cfg.clone();
        dark.exposure = 0.5;
        dark.noise_sigma = 0.0;
        let d = render_frame(&db, &cam, &intrinsics(), &dark).unwrap();
        let m = core::mean(&d, &core::no_array()).unwrap()[0];
        let full = core::mean(&a, &core::no_array()).unwrap()[0];
        assert!((m - 0.5 * full).abs() < 1.5, "{m} vs {full}");
    }

    #[test]
    fn bad_inputs_are_refused() {
        let cam = look_at(Vector3::new(3.0, 0.0, 2.5), Vector3::new(0.0, 0.0, 2.5));
        let mut db = one_face_db(Point3::new(0.0, 0.0, 2.5), 0.0, 7);
        db.dictionary = "DICT_9X9_1".into();
        assert!(matches!(
            render_frame(&db, &cam, &intrinsics(), &RenderConfig::default()),
            Err(VisionError::UnknownDictionary { .. })
        ));
        let db = one_face_db(Point3::new(0.0, 0.0, 2.5), 0.0, 50);
        assert!(render_frame(&db, &cam, &intrinsics(), &RenderConfig::default()).is_err());
        let cfg = RenderConfig {
            supersampling: 0,
            ..RenderConfig::default()
        };
        let db = one_face_db(Point3::new(0.0, 0.0, 2.5), 0.0, 7);
        assert!(matches!(
            render_frame(&db, &cam, &intrinsics(), &cfg),
            Err(VisionError::InvalidConfig(_))
        ));
    }

    #[test]
    fn sim_camera_sees_the_demo_building_from_the_body_pose() {
        let ctx = SimContext::demo();
        let rig = RigGeometry::default();
        // Stand 3 m in front of some face, facing it, the turret tilted up at it.
        let (cuboid, face) = ctx
            .world
            .markers
            .cuboids
            .iter()
            .flat_map(|c| c.faces.iter().map(move |f| (c, f)))
            .next()
            .unwrap();
        let wf = world_from_face(cuboid, face);
        let n = wf.rotation * Vector3::z();
        let at = wf.translation.vector + 3.0 * Vector3::new(n.x, n.y, 0.0).normalize();
        let heading = (-n.y).atan2(-n.x);
        ctx.body.set(Body {
            pose: pose2(at.x, at.y, heading),
            stamp_s: 12.5,
        });
        let tilt = ((wf.translation.z - 1.25) / 3.0).atan();
        let pan_tilt: SharedPanTilt = Arc::new(Mutex::new((0.0, tilt)));
        let mut cam = SimCamera::new(
            ctx.clone(),
            rig,
            Arc::clone(&pan_tilt),
            intrinsics(),
            RenderConfig::default(),
        );
        let frame = cam.grab().unwrap();
        assert_eq!((frame.index, frame.stamp_s), (0, 12.5));
        let found = detector().detect(&frame.image.to_mat().unwrap()).unwrap();
        let d = found
            .iter()
            .find(|d| d.aruco_id == face.aruco_id)
            .unwrap_or_else(|| panic!("face {} not seen; saw {found:?}", face.aruco_id));
        // The detected pose puts the face where the world has it.
        let seen = cam.world_from_camera() * d.camera_from_face;
        assert!(
            (seen.translation.vector - wf.translation.vector).norm() < 0.05,
            "{seen} vs {wf}"
        );
        // Panning away loses it; frames count on.
        *pan_tilt.lock().unwrap() = (std::f64::consts::PI, 0.0);
        let frame = cam.grab().unwrap();
        assert_eq!(frame.index, 1);
        let found = detector().detect(&frame.image.to_mat().unwrap()).unwrap();
        assert!(found.iter().all(|d| d.aruco_id != face.aruco_id) || found.is_empty());
    }

    /// The limitation in the module docs is gone with waymark's detector settings: the
    /// demo's 1.25× print on a darker surround is found at every range, as a 1.5× one.
    #[test]
    fn a_narrow_quiet_zone_is_found_at_every_range_by_our_detector() {
        let seen = |print_scale: f64, distance_m: f64| {
            let cfg = AccuracyConfig::default();
            let (db, cam) = accuracy_scene(&cfg, distance_m, 0.0);
            let render = RenderConfig {
                print_scale,
                ..RenderConfig::default()
            };
            let img = render_frame(&db, &cam, &intrinsics(), &render).unwrap();
            !detector().detect(&img).unwrap().is_empty()
        };
        for d in [1.0, 2.0, 3.0, 4.25, 6.0] {
            assert!(seen(1.25, d), "1.25× print lost at {d} m");
        }
        assert!(seen(1.5, 2.0));
    }

    #[test]
    fn accuracy_subset() {
        let cfg = AccuracyConfig {
            distances_m: vec![2.0, 6.0],
            angles_deg: vec![0.0, 55.0],
            draws: 3,
            ..AccuracyConfig::default()
        };
        let cells = accuracy_table(&cfg).unwrap();
        println!("{}", format_accuracy_table(&cells));
        assert_eq!(cells.len(), 4);
        for c in &cells {
            assert_eq!(
                c.detection_rate(),
                1.0,
                "{} m {}°",
                c.distance_m,
                c.angle_deg
            );
            assert_eq!(c.translation_errors_m.len(), 3);
            let limit = 0.01 * c.distance_m * c.distance_m;
            assert!(
                rmse(&c.translation_errors_m) < limit.max(0.02),
                "{} m {}°: {:?}",
                c.distance_m,
                c.angle_deg,
                c.translation_errors_m
            );
        }
        // 2 m, 55°: the heading is good to a degree.
        assert!(rmse(&cells[1].heading_errors_rad).to_degrees() < 1.0);
    }
}
