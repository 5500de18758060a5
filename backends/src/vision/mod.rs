//! Computer vision through OpenCV 4.6: ArUco detection and marker pose.
//!
//! Only in builds with the `opencv` feature (needs `libopencv-dev`, `clang` and
//! `libclang-dev`). The pieces:
//!
//! | module | what |
//! |---|---|
//! | [`detect`] | the [`Detector`]: ArUco detection, corner refinement scaled to the marker, optional ArUco3 fast mode and region-of-interest tracking (with the full frame searched on a schedule), IPPE pose with both solutions |
//! | [`intrinsics`] | [`Intrinsics`] read from OpenCV FileStorage (YAML or XML) |
//! | [`calibrate`] | camera calibration from chessboard images: the intrinsics file (`waymark calibrate`) |
//! | [`dictionary`] | [`Dictionary`] names as OpenCV spells them |
//! | [`mosse`] | [`mosse::MosseBridge`]: a MOSSE tracker that bridges the frames in which detection misses the marker |
//!
//! The [`Camera`] trait and its frames live in [`crate::camera`] (every build); the
//! OpenCV camera is [`OpenCvCamera`], re-exported here with them.
//!
//! This is OpenCV 4.6's contrib `aruco` API (Debian 12). OpenCV 4.7+ moved detection to
//! `objdetect::ArucoDetector`; only [`detect`] would change.

pub mod calibrate;
pub mod detect;
pub mod dictionary;
pub mod intrinsics;
pub mod mosse;

use std::path::{Path, PathBuf};

use opencv::prelude::*;

/// The OpenCV bindings this module is built on (so that callers use the same version).
pub use opencv;

pub use crate::camera::{Camera, CameraError, Frame, Image, OpenCvCamera};
pub use detect::{
    AMBIGUITY_RATIO, Aruco3, DEFAULT_FULL_FRAME_EVERY_FRAMES, Detection, Detector, DetectorConfig,
    PoseSolution, Refinement, RoiConfig, choose_solution,
};
pub use dictionary::Dictionary;
pub use intrinsics::Intrinsics;

/// Why detection, pose, intrinsics or a dictionary name failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum VisionError {
    /// A dictionary name that OpenCV does not have. Retrying does not help: use one of
    /// the names listed.
    #[error("unknown ArUco dictionary {name:?}; valid names: {valid}")]
    UnknownDictionary {
        /// The name as given.
        name: String,
        /// Every valid name, comma-separated.
        valid: String,
    },
    /// The intrinsics file cannot be opened or parsed. Retrying does not help: fix
    /// the file.
    #[error("cannot read camera intrinsics ({reason}): {}", path.display())]
    Intrinsics {
        /// What went wrong.
        reason: String,
        /// The file.
        path: PathBuf,
        /// OpenCV's error, when it raised one.
        #[source]
        source: Option<opencv::Error>,
    },
    /// An image file cannot be read or decoded. Retrying does not help.
    #[error("cannot read image ({reason}): {}", path.display())]
    Image {
        /// What went wrong.
        reason: String,
        /// The file.
        path: PathBuf,
        /// OpenCV's error, when it raised one.
        #[source]
        source: Option<opencv::Error>,
    },
    /// An image that is not 8-bit grey, BGR or BGRA (or is empty). Retrying does not
    /// help.
    #[error("unsupported image: {reason}")]
    UnsupportedImage {
        /// What is wrong with it.
        reason: String,
    },
    /// The intrinsics file lacks a key (`camera_matrix`, `distortion_coefficients`).
    /// Retrying does not help: the file is not an OpenCV calibration.
    #[error("camera intrinsics lack the key `{key}`: {}", path.display())]
    MissingKey {
        /// The missing key.
        key: &'static str,
        /// The file.
        path: PathBuf,
    },
    /// The detector configuration cannot work (a non-positive marker length …).
    /// Retrying does not help: fix the configuration.
    #[error("invalid detector configuration: {0}")]
    InvalidConfig(String),
    /// OpenCV raised an error. Usually a bad input (an empty image); retrying the same
    /// input does not help.
    #[error("OpenCV failed while {what}")]
    OpenCv {
        /// What we were doing.
        what: &'static str,
        /// OpenCV's error.
        #[source]
        source: opencv::Error,
    },
}

/// Reads an image file as OpenCV decodes it (BGR, BGRA or grey).
pub fn read_image(path: &Path) -> Result<opencv::core::Mat, VisionError> {
    let bad = |reason: &str, source: Option<opencv::Error>| VisionError::Image {
        reason: reason.to_owned(),
        path: path.to_path_buf(),
        source,
    };
    if !path.is_file() {
        return Err(bad("no such file", None));
    }
    let name = path
        .to_str()
        .ok_or_else(|| bad("the path is not UTF-8", None))?;
    let image = opencv::imgcodecs::imread(name, opencv::imgcodecs::IMREAD_UNCHANGED)
        .map_err(|e| bad("OpenCV failed to read it", Some(e)))?;
    if image.empty() {
        return Err(bad("not an image OpenCV can decode", None));
    }
    Ok(image)
}

/// Wraps an OpenCV error with what we were doing.
pub(crate) fn cv(what: &'static str) -> impl FnOnce(opencv::Error) -> VisionError {
    move |source| VisionError::OpenCv { what, source }
}
