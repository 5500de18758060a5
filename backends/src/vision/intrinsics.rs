//! Camera intrinsics from an OpenCV calibration file.
//!
//! OpenCV's `calibrateCamera` samples write FileStorage YAML or XML with the keys
//! `camera_matrix` (3×3) and `distortion_coefficients` (4, 5, 8, 12 or 14 values), and
//! usually `image_width` and `image_height`.

use std::path::{Path, PathBuf};

use nalgebra::Matrix3;
use opencv::core::{FileStorage, FileStorage_Mode, Mat};
use opencv::prelude::*;

use super::{VisionError, cv};

/// A pinhole camera with OpenCV's distortion model.
#[derive(Clone, Debug, PartialEq)]
pub struct Intrinsics {
    /// `[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`, pixels.
    pub camera_matrix: Matrix3<f64>,
    /// `k1, k2, p1, p2[, k3[, k4, k5, k6[, s1..s4[, τx, τy]]]]` (empty: no distortion).
    pub distortion: Vec<f64>,
    /// `(width, height)` in pixels of the calibrated images, when the file says.
    pub image_size: Option<(u32, u32)>,
}

impl Intrinsics {
    /// A camera without distortion.
    pub fn pinhole(fx: f64, fy: f64, cx: f64, cy: f64) -> Self {
        Intrinsics {
            camera_matrix: Matrix3::new(fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0),
            distortion: Vec::new(),
            image_size: None,
        }
    }

    /// Reads OpenCV FileStorage (`.yml`, `.yaml`, `.xml`, `.json`).
    pub fn read(path: &Path) -> Result<Self, VisionError> {
        let bad = |reason: String| VisionError::Intrinsics {
            reason,
            path: path.to_path_buf(),
            source: None,
        };
        let cv_bad = |reason: &'static str| {
            move |e: opencv::Error| VisionError::Intrinsics {
                reason: reason.to_owned(),
                path: path.to_path_buf(),
                source: Some(e),
            }
        };
        if !path.is_file() {
            return Err(bad("no such file".into()));
        }
        let name = path
            .to_str()
            .ok_or_else(|| bad("the path is not UTF-8".into()))?;
        // FileStorage throws on a malformed file; keep OpenCV's error as the source.
        let fs = FileStorage::new(name, FileStorage_Mode::READ as i32, "")
            .map_err(cv_bad("not OpenCV FileStorage"))?;
        if !fs.is_opened().map_err(cv_bad("OpenCV cannot open it"))? {
            return Err(bad("OpenCV cannot open it".into()));
        }
        let k = read_mat(&fs, "camera_matrix", path)?;
        if k.len() != 9 {
            return Err(bad(format!(
                "camera_matrix has {} values, expected 3×3",
                k.len()
            )));
        }
        let distortion = read_mat(&fs, "distortion_coefficients", path)?;
        if !matches!(distortion.len(), 0 | 4 | 5 | 8 | 12 | 14) {
            return Err(bad(format!(
                "distortion_coefficients has {} values, expected 4, 5, 8, 12 or 14",
                distortion.len()
            )));
        }
        let int = |key: &str| -> Option<u32> {
            let node = fs.get(key).ok()?;
            if node.empty().ok()? {
                return None;
            }
            node.to_i32().ok().and_then(|v| u32::try_from(v).ok())
        };
        let image_size = int("image_width").zip(int("image_height"));
        Ok(Intrinsics {
            camera_matrix: Matrix3::from_row_slice(&k),
            distortion,
            image_size,
        })
    }

    /// The camera matrix as an OpenCV `Mat` (CV_64F, 3×3).
    pub fn camera_matrix_mat(&self) -> Result<Mat, VisionError> {
        let m = &self.camera_matrix;
        let rows = [
            [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
            [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
            [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
        ];
        Mat::from_slice_2d(&rows).map_err(cv("building the camera matrix"))
    }

    /// The distortion coefficients as an OpenCV `Mat` (CV_64F, 1×N; empty without
    /// distortion).
    pub fn distortion_mat(&self) -> Result<Mat, VisionError> {
        if self.distortion.is_empty() {
            return Ok(Mat::default());
        }
        Mat::from_slice(&self.distortion)
            .and_then(|m| m.try_clone())
            .map_err(cv("building the distortion coefficients"))
    }
}

/// Reads a matrix node as row-major `f64` values.
fn read_mat(fs: &FileStorage, key: &'static str, path: &Path) -> Result<Vec<f64>, VisionError> {
    let missing = || VisionError::MissingKey {
        key,
        path: PathBuf::from(path),
    };
    let node = fs.get(key).map_err(|_| missing())?;
    if node.empty().map_err(|_| missing())? {
        return Err(missing());
    }
    let bad = |e: opencv::Error| VisionError::Intrinsics {
        reason: format!("{key} is not a matrix of numbers"),
        path: path.to_path_buf(),
        source: Some(e),
    };
    let m = node.mat().map_err(bad)?;
    if m.empty() {
        return Ok(Vec::new());
    }
    let mut m64 = Mat::default();
    m.convert_to(&mut m64, opencv::core::CV_64F, 1.0, 0.0)
        .map_err(bad)?;
    let m64 = m64.reshape(1, 1).map_err(bad)?;
    let values = m64.data_typed::<f64>().map_err(bad)?.to_vec();
    Ok(values)
}

#[cfg(test)]
mod tests {
    use super::*;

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

    #[test]
    fn reads_the_aruco_sample_calibration() {
        let Some(path) = aruco_data("single/intrinsics.yml") else {
            return;
        };
        let i = Intrinsics::read(&path).unwrap();
        assert!((i.camera_matrix[(0, 0)] - 628.158).abs() < 1e-9);
        assert!((i.camera_matrix[(1, 2)] - 260.908).abs() < 1e-9);
        assert_eq!(i.camera_matrix[(2, 2)], 1.0);
        assert_eq!(i.distortion.len(), 5);
        assert!((i.distortion[0] - 0.0995485).abs() < 1e-9);
        assert_eq!(i.image_size, Some((640, 480)));
        let k = i.camera_matrix_mat().unwrap();
        assert_eq!((k.rows(), k.cols()), (3, 3));
        assert_eq!(*k.at_2d::<f64>(0, 2).unwrap(), 324.099);
    }

    #[test]
    fn errors_name_the_file_and_the_key() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("nope.yml");
        let err = Intrinsics::read(&missing).unwrap_err().to_string();
        assert!(err.contains("nope.yml"), "{err}");

        let partial = dir.path().join("partial.yml");
        std::fs::write(
            &partial,
            "%YAML:1.0\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1., 0., 2., 0., 1., 3., 0., 0., 1. ]\n",
        )
        .unwrap();
        let err = Intrinsics::read(&partial).unwrap_err();
        assert!(
            matches!(
                err,
                VisionError::MissingKey {
                    key: "distortion_coefficients",
                    ..
                }
            ),
            "{err}"
        );
        let msg = err.to_string();
        assert!(
            msg.contains("partial.yml") && msg.contains("distortion_coefficients"),
            "{msg}"
        );

        let garbage = dir.path().join("garbage.yml");
        std::fs::write(&garbage, "this: [is not: opencv\n").unwrap();
        let err = Intrinsics::read(&garbage).unwrap_err().to_string();
        assert!(err.contains("garbage.yml"), "{err}");
    }
}
