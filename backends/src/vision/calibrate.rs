//! Camera calibration from images of a chessboard or a ChArUco board: the intrinsics
//! file that the camera backend and `waymark detect` read (`waymark calibrate`).
//!
//! - **Chessboard** (`chessboard:COLSxROWS:SQUARE_M`, inner corners): each image is
//!   searched for the board's inner corners (`findChessboardCorners` with adaptive
//!   thresholding, normalisation and the fast check, refined by `cornerSubPix`); the
//!   views in which the whole board was found go to `calibrateCamera`.
//! - **ChArUco** (`charuco:SQUARESxSQUARES:SQUARE_M:MARKER_M[:DICT]`, squares, as
//!   OpenCV and the board generators count them; `DICT_4X4_50` by default): the markers
//!   in the white squares are detected (`aruco::detectMarkers`), the chessboard corners
//!   between them interpolated (`interpolateCornersCharuco`), and the views with at
//!   least [`MIN_CHARUCO_CORNERS`] corners go to `calibrateCameraCharuco`. The board
//!   need not be whole in view: corners near the image's edges, where distortion is
//!   strongest, can be covered.
//!
//! Both fit five distortion coefficients with the principal point free. The result is
//! the camera matrix, the distortion, the image size and the RMS reprojection error.
//!
//! Decisions: at least [`MIN_VIEWS`] views with the board found are needed (fewer give
//! a focal length that depends on the views); an image in which the board is not found
//! is skipped and named in the result, and when too few remain the error names every
//! image that failed; all images must have the same size.

use std::path::PathBuf;
use std::str::FromStr;

use nalgebra::Matrix3;
use opencv::core::{self, Mat, Point2f, Point3f, Ptr, Size, TermCriteria, Vector};
use opencv::prelude::*;
use opencv::{aruco, calib3d, imgproc};

use super::{Dictionary, Intrinsics, VisionError, cv};

/// The fewest views with the board found that a calibration is made from.
pub const MIN_VIEWS: usize = 5;

/// The fewest ChArUco corners a view must show to be used (OpenCV needs 4 for a pose;
/// more keep a view that sees only a corner of the board from pulling the fit).
pub const MIN_CHARUCO_CORNERS: usize = 8;

/// A calibration board: `chessboard:COLSxROWS:SQUARE_M`, counting inner corners (a
/// board of 10 × 7 squares has 9 × 6 inner corners), or
/// `charuco:SQUARESxSQUARES:SQUARE_M:MARKER_M[:DICT]`, counting squares.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Board {
    /// Inner corners along a row.
    pub cols: u32,
    /// Inner corners along a column.
    pub rows: u32,
    /// Side of a square, metres.
    pub square_m: f64,
    /// The markers in the white squares, for a ChArUco board; `None`: a chessboard.
    pub charuco: Option<Charuco>,
}

/// The markers of a ChArUco board.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Charuco {
    /// Side of a marker, metres (smaller than the square).
    pub marker_m: f64,
    /// The dictionary the markers are from.
    pub dictionary: Dictionary,
}

impl FromStr for Board {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let usage = || {
            format!(
                "a board is chessboard:COLSxROWS:SQUARE_M, counting inner corners (e.g. \
                 chessboard:9x6:0.025), got `{s}`"
            )
        };
        let mut parts = s.trim().split(':');
        let (Some(kind), Some(size), Some(square)) = (parts.next(), parts.next(), parts.next())
        else {
            return Err(usage());
        };
        if kind == "charuco" {
            return parse_charuco(s, size, square, parts.collect());
        }
        if parts.next().is_some() {
            return Err(usage());
        }
        if kind != "chessboard" {
            return Err(format!(
                "{}; `{kind}` boards are not supported (chessboard or charuco)",
                usage()
            ));
        }
        let (c, r) = size.split_once(['x', 'X']).ok_or_else(usage)?;
        let cols: u32 = c.parse().map_err(|_| usage())?;
        let rows: u32 = r.parse().map_err(|_| usage())?;
        let square_m: f64 = square.parse().map_err(|_| usage())?;
        if cols < 3 || rows < 3 || !(square_m.is_finite() && square_m > 0.0) {
            return Err(format!(
                "{}: at least 3 × 3 inner corners and a positive square size",
                usage()
            ));
        }
        Ok(Board {
            cols,
            rows,
            square_m,
            charuco: None,
        })
    }
}

fn parse_charuco(s: &str, size: &str, square: &str, rest: Vec<&str>) -> Result<Board, String> {
    let usage = || {
        format!(
            "a ChArUco board is charuco:SQUARESxSQUARES:SQUARE_M:MARKER_M[:DICT], counting              squares (e.g. charuco:7x5:0.04:0.03:DICT_4X4_50), got `{s}`"
        )
    };
    let (marker, dict) = match rest.as_slice() {
        [m] => (*m, None),
        [m, d] => (*m, Some(*d)),
        _ => return Err(usage()),
    };
    let (c, r) = size.split_once(['x', 'X']).ok_or_else(usage)?;
    let squares_x: u32 = c.parse().map_err(|_| usage())?;
    let squares_y: u32 = r.parse().map_err(|_| usage())?;
    let square_m: f64 = square.parse().map_err(|_| usage())?;
    let marker_m: f64 = marker.parse().map_err(|_| usage())?;
    if squares_x < 3 || squares_y < 3 || !(square_m.is_finite() && square_m > 0.0) {
        return Err(format!(
            "{}: at least 3 × 3 squares and a positive square size",
            usage()
        ));
    }
    if !(marker_m.is_finite() && marker_m > 0.0 && marker_m < square_m) {
        return Err(format!(
            "{}: the marker must be smaller than the square",
            usage()
        ));
    }
    let dictionary = match dict {
        None => Dictionary::default(),
        Some(d) => d.parse().map_err(|e| format!("{}: {e}", usage()))?,
    };
    Ok(Board {
        cols: squares_x - 1,
        rows: squares_y - 1,
        square_m,
        charuco: Some(Charuco {
            marker_m,
            dictionary,
        }),
    })
}

impl Board {
    /// The inner corners in the board's frame (x along a row, y down the columns, on
    /// the plane z = 0), in the order OpenCV finds them.
    pub fn object_points(&self) -> Vector<Point3f> {
        let mut v = Vector::new();
        for r in 0..self.rows {
            for c in 0..self.cols {
                v.push(Point3f::new(
                    (f64::from(c) * self.square_m) as f32,
                    (f64::from(r) * self.square_m) as f32,
                    0.0,
                ));
            }
        }
        v
    }

    fn size(&self) -> Size {
        Size::new(self.cols as i32, self.rows as i32)
    }

    /// The board as OpenCV's `CharucoBoard` (squares = inner corners + 1); `None` for a
    /// chessboard.
    pub fn charuco_board(&self) -> Result<Option<Ptr<aruco::CharucoBoard>>, VisionError> {
        let Some(c) = self.charuco else {
            return Ok(None);
        };
        let dict = c.dictionary.load()?;
        aruco::CharucoBoard::create(
            self.cols as i32 + 1,
            self.rows as i32 + 1,
            self.square_m as f32,
            c.marker_m as f32,
            &dict,
        )
        .map(Some)
        .map_err(cv("creating the ChArUco board"))
    }

    /// How the board is named to a person (`9×6 chessboard`, `7×5 ChArUco board`).
    fn describe(&self) -> String {
        match self.charuco {
            None => format!("{}×{} chessboard", self.cols, self.rows),
            Some(_) => format!("{}×{} ChArUco board", self.cols + 1, self.rows + 1),
        }
    }
}

fn grey_of(image: &Mat) -> Result<Mat, VisionError> {
    if image.channels() == 1 {
        return Ok(image.clone());
    }
    let mut g = Mat::default();
    imgproc::cvt_color_def(image, &mut g, imgproc::COLOR_BGR2GRAY)
        .map_err(cv("converting to grey"))?;
    Ok(g)
}

/// The ChArUco corners seen in one view: their pixels, and their ids (corner `i` is inner
/// corner `i % cols`, `i / cols` of the board).
pub type CharucoCorners = (Vector<Point2f>, Vector<i32>);

/// Finds the ChArUco corners in one image: their pixels and ids, or `None` when fewer
/// than [`MIN_CHARUCO_CORNERS`] are seen.
pub fn find_charuco_corners(
    image: &Mat,
    board: &mut Ptr<aruco::CharucoBoard>,
) -> Result<Option<CharucoCorners>, VisionError> {
    let grey = grey_of(image)?;
    let mut corners = Vector::<Vector<Point2f>>::new();
    let mut ids = Vector::<i32>::new();
    let mut rejected = Vector::<Vector<Point2f>>::new();
    let params = aruco::DetectorParameters::create().map_err(cv("creating detector parameters"))?;
    let dict = board.dictionary();
    aruco::detect_markers(&grey, &dict, &mut corners, &mut ids, &params, &mut rejected)
        .map_err(cv("detecting the board's markers"))?;
    if ids.len() < 2 {
        return Ok(None);
    }
    let mut ch_corners = Vector::<Point2f>::new();
    let mut ch_ids = Vector::<i32>::new();
    let n = aruco::interpolate_corners_charuco_def(
        &corners,
        &ids,
        &grey,
        board,
        &mut ch_corners,
        &mut ch_ids,
    )
    .map_err(cv("interpolating the ChArUco corners"))?;
    if (n.max(0) as usize) < MIN_CHARUCO_CORNERS {
        return Ok(None);
    }
    Ok(Some((ch_corners, ch_ids)))
}

/// What a calibration found.
#[derive(Clone, Debug)]
pub struct Calibration {
    /// The intrinsics (with the image size).
    pub intrinsics: Intrinsics,
    /// RMS reprojection error over every corner of every view used, pixels.
    pub rms_px: f64,
    /// The images the board was found in.
    pub used: Vec<PathBuf>,
    /// The images skipped, with why.
    pub skipped: Vec<(PathBuf, String)>,
}

/// Finds the board's inner corners in one image (grey or colour), refined to subpixel;
/// `None` when the whole board is not there.
pub fn find_corners(image: &Mat, board: &Board) -> Result<Option<Vector<Point2f>>, VisionError> {
    let grey = grey_of(image)?;
    let mut corners = Vector::<Point2f>::new();
    let found = calib3d::find_chessboard_corners(
        &grey,
        board.size(),
        &mut corners,
        calib3d::CALIB_CB_ADAPTIVE_THRESH
            | calib3d::CALIB_CB_NORMALIZE_IMAGE
            // An image without the board is refused in milliseconds, not seconds.
            | calib3d::CALIB_CB_FAST_CHECK,
    )
    .map_err(cv("searching for the chessboard"))?;
    if !found || corners.len() != (board.cols * board.rows) as usize {
        return Ok(None);
    }
    let criteria = TermCriteria::new(core::TermCriteria_COUNT + core::TermCriteria_EPS, 50, 1e-4)
        .map_err(cv("setting the corner criteria"))?;
    imgproc::corner_sub_pix(
        &grey,
        &mut corners,
        Size::new(11, 11),
        Size::new(-1, -1),
        criteria,
    )
    .map_err(cv("refining the chessboard corners"))?;
    Ok(Some(corners))
}

/// Calibrates from `images` (path, decoded image). Errors: fewer than [`MIN_VIEWS`]
/// images with the board found ([`VisionError::InvalidConfig`] naming the images that
/// failed), images of different sizes, or OpenCV failing.
pub fn calibrate(images: &[(PathBuf, Mat)], board: &Board) -> Result<Calibration, VisionError> {
    let mut charuco = board.charuco_board()?;
    let mut object = Vector::<Vector<Point3f>>::new();
    let mut points = Vector::<Vector<Point2f>>::new();
    let mut point_ids = Vector::<Vector<i32>>::new();
    let (mut used, mut skipped) = (Vec::new(), Vec::new());
    let mut size: Option<Size> = None;
    for (path, image) in images {
        let s = image.size().map_err(cv("reading an image's size"))?;
        if let Some(first) = size
            && first != s
        {
            return Err(VisionError::InvalidConfig(format!(
                "{} is {}×{}, the first image {}×{}: calibrate one camera mode at a time",
                path.display(),
                s.width,
                s.height,
                first.width,
                first.height
            )));
        }
        size = Some(s);
        let found = match &mut charuco {
            Some(cb) => find_charuco_corners(image, cb)?.map(|(c, ids)| {
                point_ids.push(ids);
                c
            }),
            None => find_corners(image, board)?,
        };
        match found {
            Some(c) => {
                object.push(board.object_points());
                points.push(c);
                used.push(path.clone());
            }
            None => skipped.push((
                path.clone(),
                match charuco {
                    None => format!(
                        "no {} found (the whole board must be in view, sharp)",
                        board.describe()
                    ),
                    Some(_) => format!(
                        "fewer than {MIN_CHARUCO_CORNERS} corners of the {} found (its                          markers must be sharp and of the dictionary {})",
                        board.describe(),
                        board.charuco.map(|c| c.dictionary.name()).unwrap_or_default()
                    ),
                },
            )),
        }
    }
    let Some(size) = size.filter(|_| used.len() >= MIN_VIEWS) else {
        let failed: Vec<String> = skipped
            .iter()
            .map(|(p, _)| p.display().to_string())
            .collect();
        return Err(VisionError::InvalidConfig(format!(
            "the board was found in {} of {} images; at least {MIN_VIEWS} are needed{}",
            used.len(),
            images.len(),
            if failed.is_empty() {
                String::new()
            } else {
                format!(". Not found in: {}", failed.join(", "))
            }
        )));
    };
    let mut k = Mat::default();
    let mut dist = Mat::default();
    let mut rvecs = Vector::<Mat>::new();
    let mut tvecs = Vector::<Mat>::new();
    let criteria = TermCriteria::new(core::TermCriteria_COUNT + core::TermCriteria_EPS, 100, 1e-9)
        .map_err(cv("setting the calibration criteria"))?;
    let rms_px = match &charuco {
        Some(cb) => aruco::calibrate_camera_charuco(
            &points, &point_ids, cb, size, &mut k, &mut dist, &mut rvecs, &mut tvecs, 0, criteria,
        ),
        None => calib3d::calibrate_camera(
            &object, &points, size, &mut k, &mut dist, &mut rvecs, &mut tvecs, 0, criteria,
        ),
    }
    .map_err(cv("calibrating the camera"))?;
    let mut m = [0.0f64; 9];
    for (i, v) in m.iter_mut().enumerate() {
        *v = *k
            .at_2d::<f64>((i / 3) as i32, (i % 3) as i32)
            .map_err(cv("reading the camera matrix"))?;
    }
    let mut distortion = Vec::new();
    for i in 0..dist.total() {
        distortion.push(
            *dist
                .at::<f64>(i as i32)
                .map_err(cv("reading the distortion"))?,
        );
    }
    if !(rms_px.is_finite() && m.iter().chain(&distortion).all(|v| v.is_finite()) && m[0] > 0.0) {
        return Err(VisionError::InvalidConfig(format!(
            "the calibration did not converge on {} images (the views are too alike: \
             tilt the board more, and move it nearer and farther)",
            used.len()
        )));
    }
    Ok(Calibration {
        intrinsics: Intrinsics {
            camera_matrix: Matrix3::from_row_slice(&m),
            distortion,
            image_size: Some((size.width as u32, size.height as u32)),
        },
        rms_px,
        used,
        skipped,
    })
}

/// The intrinsics as OpenCV FileStorage YAML (`camera_matrix`, `distortion_coefficients`,
/// `image_width`, `image_height`, and the RMS error as `avg_reprojection_error`), the
/// file [`Intrinsics::read`] reads back.
pub fn to_yaml(intrinsics: &Intrinsics, rms_px: f64) -> String {
    let m = &intrinsics.camera_matrix;
    let k: Vec<String> = (0..9)
        .map(|i| format!("{:.10e}", m[(i / 3, i % 3)]))
        .collect();
    let d: Vec<String> = intrinsics
        .distortion
        .iter()
        .map(|v| format!("{v:.10e}"))
        .collect();
    let mut s = String::from("%YAML:1.0\n---\n");
    if let Some((w, h)) = intrinsics.image_size {
        s.push_str(&format!("image_width: {w}\nimage_height: {h}\n"));
    }
    s.push_str(&format!(
        "camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ {} ]\n",
        k.join(", ")
    ));
    s.push_str(&format!(
        "distortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: {}\n   dt: d\n   data: [ {} ]\n",
        d.len(),
        d.join(", ")
    ));
    s.push_str(&format!("avg_reprojection_error: {rms_px:.6}\n"));
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::camera::render_chessboard;
    use waymark_maps::pose::Pose3;

    #[test]
    fn boards_parse_and_bad_ones_say_the_form() {
        assert_eq!(
            "chessboard:9x6:0.025".parse::<Board>(),
            Ok(Board {
                cols: 9,
                rows: 6,
                square_m: 0.025,
                charuco: None,
            })
        );
        for bad in [
            "chessboard:9x6",
            "chessboard:2x6:0.02",
            "chessboard:9x6:-1",
            "circles:4x11:0.02",
        ] {
            let e = bad.parse::<Board>().unwrap_err();
            assert!(e.contains("chessboard:COLSxROWS:SQUARE_M"), "{bad}: {e}");
        }
        // ChArUco counts squares; the dictionary is optional.
        assert_eq!(
            "charuco:7x5:0.04:0.03".parse::<Board>(),
            Ok(Board {
                cols: 6,
                rows: 4,
                square_m: 0.04,
                charuco: Some(Charuco {
                    marker_m: 0.03,
                    dictionary: Dictionary::Dict4x4_50
                }),
            })
        );
        let b: Board = "charuco:7x5:0.04:0.03:DICT_5X5_100".parse().unwrap();
        assert_eq!(b.charuco.unwrap().dictionary, Dictionary::Dict5x5_100);
        for bad in [
            "charuco:5x7:0.04",
            "charuco:5x7:0.04:0.05",
            "charuco:2x7:0.04:0.03",
            "charuco:5x7:0.04:0.03:DICT_9X9_1",
            "charuco:5x7:0.04:0.03:DICT_4X4_50:x",
        ] {
            let e = bad.parse::<Board>().unwrap_err();
            assert!(
                e.contains("charuco:SQUARESxSQUARES:SQUARE_M:MARKER_M"),
                "{bad}: {e}"
            );
        }
    }

    /// Views of the board from 0.6 to 1.1 m, turned up to 35° about both axes.
    fn views() -> Vec<Pose3> {
        let mut v = Vec::new();
        for (i, (ax, ay, d)) in [
            (0.0, 0.0, 0.8),
            (25.0, 0.0, 0.9),
            (-25.0, 0.0, 0.9),
            (0.0, 30.0, 0.8),
            (0.0, -30.0, 0.8),
            (20.0, 20.0, 1.0),
            (-20.0, -25.0, 0.7),
            (15.0, -35.0, 1.1),
            (-30.0, 15.0, 0.9),
            (10.0, 10.0, 0.6),
        ]
        .into_iter()
        .enumerate()
        {
            let rot = nalgebra::UnitQuaternion::from_euler_angles(
                f64::to_radians(ax),
                f64::to_radians(ay),
                0.02 * i as f64,
            );
            // The board's centre (0.16 m, 0.10 m in its frame) on the optical axis.
            let centre = nalgebra::Vector3::new(0.16, 0.10, 0.0);
            let t = nalgebra::Vector3::new(0.03 * (i as f64 % 3.0 - 1.0), 0.0, d) - rot * centre;
            v.push(Pose3::from_parts(t.into(), rot));
        }
        v
    }

    /// The camera of [`views`] (fx = fy = 1400, centre 959.5, 539.5) within 1 % in focal
    /// length and 1 px in principal point, RMS under 0.5 px.
    fn assert_known_camera(c: &Calibration, board: &str) {
        let k = c.intrinsics.camera_matrix;
        println!(
            "{board}: fx {:.2} fy {:.2} cx {:.2} cy {:.2}, RMS {:.3} px, {} used, skipped {:?}",
            k[(0, 0)],
            k[(1, 1)],
            k[(0, 2)],
            k[(1, 2)],
            c.rms_px,
            c.used.len(),
            c.skipped
        );
        assert!((k[(0, 0)] / 1400.0 - 1.0).abs() < 0.01, "fx {}", k[(0, 0)]);
        assert!((k[(1, 1)] / 1400.0 - 1.0).abs() < 0.01, "fy {}", k[(1, 1)]);
        assert!((k[(0, 2)] - 959.5).abs() < 1.0, "cx {}", k[(0, 2)]);
        assert!((k[(1, 2)] - 539.5).abs() < 1.0, "cy {}", k[(1, 2)]);
        assert!(c.rms_px < 0.5, "{}", c.rms_px);
    }

    #[test]
    fn rendered_boards_give_back_the_known_camera_within_1_percent_and_1_px() {
        let truth = Intrinsics::pinhole(1400.0, 1400.0, 959.5, 539.5);
        let board = Board {
            cols: 9,
            rows: 6,
            square_m: 0.04,
            charuco: None,
        };
        let images: Vec<(PathBuf, Mat)> = views()
            .iter()
            .enumerate()
            .map(|(i, pose)| {
                let img = render_chessboard(&board, pose, &truth, 1920, 1080).unwrap();
                (PathBuf::from(format!("view{i}.png")), img)
            })
            .collect();
        let c = calibrate(&images, &board).unwrap();
        assert_known_camera(&c, "chessboard");
        let k = c.intrinsics.camera_matrix;
        // The file reads back.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("camera.yml");
        std::fs::write(&path, to_yaml(&c.intrinsics, c.rms_px)).unwrap();
        let back = Intrinsics::read(&path).unwrap();
        assert!((back.camera_matrix - k).abs().max() < 1e-6);
        assert_eq!(back.image_size, Some((1920, 1080)));
        assert_eq!(back.distortion.len(), 5);
    }

    #[test]
    fn rendered_charuco_boards_give_back_the_known_camera_even_from_partial_views() {
        let truth = Intrinsics::pinhole(1400.0, 1400.0, 959.5, 539.5);
        // 10 × 7 squares: 9 × 6 inner corners, as the chessboard of the views.
        let board: Board = "charuco:10x7:0.04:0.03".parse().unwrap();
        let mut poses = views();
        // Two views that see only part of the board (a chessboard could not use them).
        for (dx, dy) in [(0.45, 0.0), (-0.40, 0.22)] {
            let p = poses[0];
            poses.push(Pose3::from_parts(
                (p.translation.vector + nalgebra::Vector3::new(dx, dy, 0.0)).into(),
                p.rotation,
            ));
        }
        let images: Vec<(PathBuf, Mat)> = poses
            .iter()
            .enumerate()
            .map(|(i, pose)| {
                let img = render_chessboard(&board, pose, &truth, 1920, 1080).unwrap();
                (PathBuf::from(format!("view{i}.png")), img)
            })
            .collect();
        // The partial views show some of the 9 × 6 corners, not all.
        let mut cb = board.charuco_board().unwrap().unwrap();
        for (p, img) in &images[10..] {
            let (corners, _) = find_charuco_corners(img, &mut cb).unwrap().unwrap();
            assert!(corners.len() < 54, "{} shows the whole board", p.display());
        }
        let c = calibrate(&images, &board).unwrap();
        assert_known_camera(&c, "ChArUco");
        assert_eq!(c.used.len(), 12, "skipped {:?}", c.skipped);

        // A blank image, and a board of another dictionary, are skipped by name.
        let blank =
            Mat::new_rows_cols_with_default(1080, 1920, core::CV_8UC1, core::Scalar::all(128.0))
                .unwrap();
        let other: Board = "charuco:10x7:0.04:0.03:DICT_6X6_50".parse().unwrap();
        let mut few: Vec<(PathBuf, Mat)> = images[..3].to_vec();
        few.push((PathBuf::from("blank.png"), blank));
        let err = calibrate(&few, &board).unwrap_err().to_string();
        assert!(err.contains("found in 3 of 4 images"), "{err}");
        assert!(err.contains("blank.png"), "{err}");
        let err = calibrate(&images[..6], &other).unwrap_err().to_string();
        assert!(err.contains("found in 0 of 6 images"), "{err}");
    }

    #[test]
    fn too_few_boards_is_an_error_naming_the_images_that_failed() {
        let truth = Intrinsics::pinhole(1400.0, 1400.0, 959.5, 539.5);
        let board = Board {
            cols: 9,
            rows: 6,
            square_m: 0.04,
            charuco: None,
        };
        let poses = views();
        let mut images: Vec<(PathBuf, Mat)> = poses[..3]
            .iter()
            .enumerate()
            .map(|(i, p)| {
                (
                    PathBuf::from(format!("good{i}.png")),
                    render_chessboard(&board, p, &truth, 1920, 1080).unwrap(),
                )
            })
            .collect();
        let blank =
            Mat::new_rows_cols_with_default(1080, 1920, core::CV_8UC1, core::Scalar::all(128.0))
                .unwrap();
        images.push((PathBuf::from("blank.png"), blank));
        let err = calibrate(&images, &board).unwrap_err().to_string();
        assert!(err.contains("found in 3 of 4 images"), "{err}");
        assert!(err.contains("blank.png"), "{err}");
        // Different sizes are refused.
        let small =
            Mat::new_rows_cols_with_default(480, 640, core::CV_8UC1, core::Scalar::all(128.0))
                .unwrap();
        images.push((PathBuf::from("small.png"), small));
        let err = calibrate(&images, &board).unwrap_err().to_string();
        assert!(err.contains("small.png is 640×480"), "{err}");
    }
}
