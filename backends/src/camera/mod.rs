//! Cameras: a source of timestamped frames, in every build.
//!
//! The [`Camera`] trait, its [`Frame`] and [`Image`], [`CameraError`] and the
//! [`CameraConfig`] that picks a backend compile without OpenCV; the backends need it:
//!
//! | `backend` | what | where | feature |
//! |---|---|---|---|
//! | `opencv` | OpenCV `VideoCapture`: a device, a video file, or an image sequence that replays a recorded session | `camera::opencv` (`OpenCvCamera`) | `opencv` |
//! | `sim` | the rendered camera of the simulated world: the cuboid faces as the turret camera sees them from the body's true pose | `crate::sim::camera` (`SimCamera`) | `opencv` (it warps with OpenCV) |
//!
//! In a build without the feature, choosing either gives [`CameraError::NotInBuild`]
//! naming it.
//!
//! ```toml
//! [localizer.camera]
//! backend = "opencv"
//! source = { device = 0 }          # or { file = "walk.mp4" }, { images = "run/frame_%04d.png" }
//! intrinsics = "camera.yml"        # OpenCV FileStorage: camera_matrix, distortion_coefficients
//! # fps_hz = 15                    # stamps of a file or image sequence
//! ```

#[cfg(feature = "opencv")]
pub mod opencv;

pub mod conformance;

use std::path::PathBuf;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::open::{NotInBuild, OpenContext};

#[cfg(feature = "opencv")]
pub use self::opencv::OpenCvCamera;

/// A foreign error kept as the source of ours.
pub type SourceError = Arc<dyn std::error::Error + Send + Sync + 'static>;

/// How the bytes of an [`Image`] are laid out: rows top to bottom, pixels left to
/// right, no padding.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum PixelFormat {
    /// One byte of grey per pixel.
    Gray8,
    /// Three bytes per pixel: blue, green, red (OpenCV's order).
    Bgr8,
}

impl PixelFormat {
    /// Bytes per pixel.
    pub fn channels(self) -> usize {
        match self {
            Self::Gray8 => 1,
            Self::Bgr8 => 3,
        }
    }
}

/// An 8-bit image: grey or BGR, tightly packed.
///
/// Plain bytes in every build. With the `opencv` feature an image can also hold an
/// OpenCV `Mat` as it came from the capture or the renderer, so that handing it to the
/// detector copies nothing (`Image::from_mat`, `Image::to_mat`).
#[derive(Debug)]
pub struct Image {
    width: u32,
    height: u32,
    format: PixelFormat,
    pixels: Pixels,
}

#[derive(Debug)]
enum Pixels {
    Bytes(Vec<u8>),
    /// Continuous, `CV_8UC1` or `CV_8UC3`, of the image's size (checked on entry).
    #[cfg(feature = "opencv")]
    Mat(::opencv::core::Mat),
}

/// An image whose bytes do not fit its size and format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{len} bytes of pixels do not make a {width}×{height} {format:?} image ({expected} bytes)")]
pub struct ImageSizeError {
    /// The width given, pixels.
    pub width: u32,
    /// The height given, pixels.
    pub height: u32,
    /// The format given.
    pub format: PixelFormat,
    /// The bytes that size and format need.
    pub expected: usize,
    /// The bytes given.
    pub len: usize,
}

impl Image {
    /// An image from its bytes (rows top to bottom, no padding).
    pub fn new(
        width: u32,
        height: u32,
        format: PixelFormat,
        bytes: Vec<u8>,
    ) -> Result<Self, ImageSizeError> {
        let expected = width as usize * height as usize * format.channels();
        if bytes.len() != expected {
            return Err(ImageSizeError {
                width,
                height,
                format,
                expected,
                len: bytes.len(),
            });
        }
        Ok(Self {
            width,
            height,
            format,
            pixels: Pixels::Bytes(bytes),
        })
    }

    /// Width, pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height, pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The pixel format.
    pub fn format(&self) -> PixelFormat {
        self.format
    }

    /// The pixels, rows top to bottom (`width × height × channels` bytes).
    pub fn bytes(&self) -> &[u8] {
        match &self.pixels {
            Pixels::Bytes(b) => b,
            #[cfg(feature = "opencv")]
            Pixels::Mat(m) => {
                use ::opencv::prelude::MatTraitConstManual;
                // Continuous by construction, so this cannot fail.
                m.data_bytes().unwrap_or(&[])
            }
        }
    }

    /// The pixels, writable (a test covers the lens by zeroing them).
    pub fn bytes_mut(&mut self) -> &mut [u8] {
        match &mut self.pixels {
            Pixels::Bytes(b) => b,
            #[cfg(feature = "opencv")]
            Pixels::Mat(m) => {
                use ::opencv::prelude::MatTraitManual;
                m.data_bytes_mut().unwrap_or(&mut [])
            }
        }
    }
}

/// One image from a camera.
#[derive(Debug)]
pub struct Frame {
    /// The image: BGR (3 channels) or grey (1 channel).
    pub image: Image,
    /// When the frame was taken, seconds: for a device the host's monotonic clock at
    /// grab, relative to the camera's clock origin; for a file, `index / fps`; for the
    /// rendered sim camera, the simulated body's clock.
    pub stamp_s: f64,
    /// 0 for the first frame delivered by the source, then +1 per frame read (a device
    /// may skip numbers when a slow consumer lets frames be dropped).
    pub index: u64,
}

/// A source of frames.
///
/// Object-safe and `Send`, so a localizer can hold a `Box<dyn Camera>` and run it on
/// its own thread.
pub trait Camera: Send {
    /// The camera's name, for logs and errors (the device or the path).
    fn name(&self) -> &str;

    /// The next frame; blocks at most the stall timeout.
    fn grab(&mut self) -> Result<Frame, CameraError>;

    /// Now on the clock the camera stamps its frames with, seconds, when that is a clock
    /// of its own (a live device stamps by the host clock from when it was opened);
    /// `None` when the stamps are already on the run's clock (the rendered camera) or
    /// are a recording's own (files). The localizer moves a live camera's stamps onto
    /// the run's clock with it: a frame `clock_s() − stamp_s` old was measured that long
    /// before the poll.
    fn clock_s(&self) -> Option<f64> {
        None
    }
}

/// Why a camera gave no frame.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CameraError {
    /// The chosen backend is not in this build. Retrying does not help: rebuild with
    /// the feature it names.
    #[error(transparent)]
    NotInBuild(#[from] NotInBuild),
    /// The configuration cannot work (a non-positive frame rate or stall timeout, the
    /// sim camera without a simulated world …). Retrying does not help: fix it.
    #[error("invalid camera configuration: {reason}")]
    InvalidConfig {
        /// What is wrong.
        reason: String,
    },
    /// The device or file cannot be opened (absent, busy, unsupported format).
    /// Retrying may help for a device that is being plugged in; not for a missing file.
    #[error("cannot open camera ({reason}): {camera}")]
    Open {
        /// What went wrong.
        reason: String,
        /// The device or path.
        camera: String,
        /// The library's error, when it raised one.
        #[source]
        source: Option<SourceError>,
    },
    /// No frame arrived within the stall timeout: the camera was unplugged, hangs or
    /// is starved of bandwidth. Retrying `grab` is allowed (the reader keeps trying);
    /// the localizer should report that it is not tracking.
    #[error("camera stalled: no frame for {waited_s:.2} s: {camera}")]
    Stalled {
        /// How long `grab` waited, seconds.
        waited_s: f64,
        /// The device or path.
        camera: String,
    },
    /// A file or image sequence has no more frames. Retrying does not help.
    #[error("end of stream after {frames} frames: {camera}")]
    EndOfStream {
        /// Frames delivered.
        frames: u64,
        /// The path.
        camera: String,
    },
    /// Reading or rendering a frame failed. The reader has stopped; retrying does not
    /// help: reopen the camera.
    #[error("camera failed while reading a frame: {camera}")]
    Failed {
        /// The device or path.
        camera: String,
        /// What the library said.
        #[source]
        source: SourceError,
    },
}

/// What an `opencv` camera opens.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum CameraSource {
    /// A camera device by index (`0` is `/dev/video0`): `{ device = 0 }`.
    Device(i32),
    /// A video file (through FFmpeg or GStreamer: frames come as BGR):
    /// `{ file = "walk.mp4" }`.
    File(PathBuf),
    /// An image sequence with a printf pattern (grey PNGs come back grey):
    /// `{ images = "run/frame_%04d.png" }`.
    Images(PathBuf),
}

impl std::fmt::Display for CameraSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Device(i) => write!(f, "camera device {i}"),
            Self::File(p) | Self::Images(p) => write!(f, "{}", p.display()),
        }
    }
}

/// Settings of the `opencv` camera: `[… camera] backend = "opencv"`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OpenCvCameraConfig {
    /// What to open (default: device 0).
    pub source: CameraSource,
    /// Frame rate for file stamps (`index / fps_hz`). `None`: the rate the file
    /// reports, else 30 Hz. Ignored for devices, which are stamped by the host clock.
    pub fps_hz: Option<f64>,
    /// How long a grab waits before reporting [`CameraError::Stalled`], seconds
    /// (default 0.5).
    pub stall_timeout_s: f64,
    /// The camera's intrinsics: OpenCV FileStorage YAML with `camera_matrix` and
    /// `distortion_coefficients` (default `camera.yml`). Read by whoever detects
    /// markers in the frames (the `aruco` localizer).
    pub intrinsics: PathBuf,
}

impl Default for OpenCvCameraConfig {
    fn default() -> Self {
        Self {
            source: CameraSource::Device(0),
            fps_hz: None,
            stall_timeout_s: 0.5,
            intrinsics: PathBuf::from("camera.yml"),
        }
    }
}

/// Settings of the rendered sim camera: `[… camera] backend = "sim"`. A pinhole camera
/// without distortion, principal point at the image centre.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimCameraConfig {
    /// Image width, pixels (default 1920).
    pub width_px: u32,
    /// Image height, pixels (default 1080).
    pub height_px: u32,
    /// Focal length, pixels (default 1400: about 69° horizontal field of view at 1920).
    pub focal_length_px: f64,
    /// Gaussian grey noise, grey levels of 255 (default 2).
    pub noise_sigma: f64,
    /// Gaussian blur, pixels (default 0.5).
    pub blur_sigma_px: f64,
    /// Seed of the noise; frame `i` uses `seed + i`.
    pub seed: u64,
    /// Stretches of the run's clock, `[start_s, end_s]` seconds, in which the camera
    /// delivers no frame (every grab is [`CameraError::Stalled`]): the fault injection of
    /// the rig's simulation, as a USB camera that hangs (default none).
    pub stalls: Vec<[f64; 2]>,
}

impl Default for SimCameraConfig {
    fn default() -> Self {
        Self {
            width_px: 1920,
            height_px: 1080,
            focal_length_px: 1400.0,
            noise_sigma: 2.0,
            blur_sigma_px: 0.5,
            seed: 0,
            stalls: Vec::new(),
        }
    }
}

impl SimCameraConfig {
    /// `fx, fy, cx, cy` of the rendered pinhole camera, pixels.
    pub fn pinhole(&self) -> [f64; 4] {
        [
            self.focal_length_px,
            self.focal_length_px,
            (f64::from(self.width_px) - 1.0) / 2.0,
            (f64::from(self.height_px) - 1.0) / 2.0,
        ]
    }

    /// Checks that the settings can render.
    pub fn validate(&self) -> Result<(), CameraError> {
        let bad = |reason: String| Err(CameraError::InvalidConfig { reason });
        if self.width_px == 0 || self.height_px == 0 || self.width_px > 16384 {
            return bad(format!(
                "the sim camera's image size {}×{} cannot be rendered",
                self.width_px, self.height_px
            ));
        }
        if !(self.focal_length_px.is_finite() && self.focal_length_px > 0.0) {
            return bad(format!(
                "focal_length_px must be a positive number of pixels, got {}",
                self.focal_length_px
            ));
        }
        let non_negative = |v: f64| v.is_finite() && v >= 0.0;
        if !(non_negative(self.noise_sigma) && non_negative(self.blur_sigma_px)) {
            return bad("noise_sigma and blur_sigma_px must be zero or more".to_owned());
        }
        if let Some([a, b]) = self
            .stalls
            .iter()
            .find(|[a, b]| !(a.is_finite() && b.is_finite() && a < b))
        {
            return bad(format!(
                "a stall is [start_s, end_s] with start before end, got [{a}, {b}]"
            ));
        }
        Ok(())
    }
}

/// Picks and configures a camera backend: `backend = "opencv"` or `"sim"`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "backend", rename_all = "snake_case", deny_unknown_fields)]
pub enum CameraConfig {
    /// OpenCV `VideoCapture` (feature `opencv`).
    Opencv(OpenCvCameraConfig),
    /// The rendered camera of the simulated world (feature `opencv`).
    Sim(SimCameraConfig),
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self::Opencv(OpenCvCameraConfig::default())
    }
}

impl CameraConfig {
    /// The backend's name in the config.
    pub fn backend(&self) -> &'static str {
        match self {
            Self::Opencv(_) => "opencv",
            Self::Sim(_) => "sim",
        }
    }

    /// Opens the configured backend. The `sim` camera needs the simulated world
    /// (`ctx.sim`) and sits on `ctx.rig`, looking straight ahead (the `aruco` localizer
    /// opens it with a pan and tilt it keeps up to date); `opencv` ignores the context.
    pub fn open(&self, ctx: &OpenContext<'_>) -> Result<Box<dyn Camera>, CameraError> {
        #[cfg(feature = "opencv")]
        {
            match self {
                Self::Opencv(config) => Ok(Box::new(OpenCvCamera::open(config)?)),
                Self::Sim(config) => {
                    let sim = ctx
                        .require_sim("camera", "sim")
                        .map_err(|reason| CameraError::InvalidConfig { reason })?;
                    let pan_tilt = std::sync::Arc::new(std::sync::Mutex::new((0.0, 0.0)));
                    Ok(Box::new(crate::sim::camera::SimCamera::from_config(
                        sim.clone(),
                        ctx.rig,
                        pan_tilt,
                        config,
                    )?))
                }
            }
        }
        #[cfg(not(feature = "opencv"))]
        {
            let _ = ctx;
            Err(self.not_in_build().into())
        }
    }

    /// The error for this backend in a build without OpenCV.
    pub fn not_in_build(&self) -> NotInBuild {
        NotInBuild {
            kind: "camera",
            backend: self.backend(),
            feature: Some("opencv"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn images_check_their_size() {
        let img = Image::new(4, 2, PixelFormat::Bgr8, vec![7; 24]).unwrap();
        assert_eq!(
            (img.width(), img.height(), img.format()),
            (4, 2, PixelFormat::Bgr8)
        );
        assert_eq!(img.bytes().len(), 24);
        let err = Image::new(4, 2, PixelFormat::Gray8, vec![0; 7]).unwrap_err();
        assert_eq!(err.expected, 8);
        assert!(err.to_string().contains("4×2"), "{err}");
        let mut img = Image::new(2, 2, PixelFormat::Gray8, vec![9; 4]).unwrap();
        img.bytes_mut().fill(0);
        assert_eq!(img.bytes(), [0; 4]);
    }

    #[test]
    fn config_reads_from_toml() {
        let c: CameraConfig = toml_like(
            r#"{"backend":"opencv","source":{"images":"run/frame_%04d.png"},"fps_hz":15}"#,
        );
        let CameraConfig::Opencv(o) = c else {
            panic!("not opencv")
        };
        assert_eq!(o.source, CameraSource::Images("run/frame_%04d.png".into()));
        assert_eq!(o.fps_hz, Some(15.0));
        assert_eq!(o.stall_timeout_s, 0.5);
        let c: CameraConfig = toml_like(r#"{"backend":"sim","focal_length_px":900}"#);
        assert_eq!(
            c,
            CameraConfig::Sim(SimCameraConfig {
                focal_length_px: 900.0,
                ..SimCameraConfig::default()
            })
        );
        for bad in [
            r#"{"backend":"sim","focal":900}"#,
            r#"{"backend":"opencv","device":0}"#,
            r#"{"backend":"opencv","source":{"usb":0}}"#,
        ] {
            let err = serde_json::from_str::<CameraConfig>(bad).unwrap_err();
            assert!(err.to_string().contains("unknown"), "{bad}: {err}");
        }
    }

    fn toml_like(json: &str) -> CameraConfig {
        serde_json::from_str(json).unwrap()
    }

    #[cfg(not(feature = "opencv"))]
    #[test]
    fn without_opencv_both_backends_say_which_feature_they_need() {
        for c in [
            CameraConfig::default(),
            CameraConfig::Sim(SimCameraConfig::default()),
        ] {
            let err = c.open(&OpenContext::default()).err().expect("opened");
            assert!(matches!(err, CameraError::NotInBuild(_)));
            assert_eq!(
                err.to_string(),
                format!(
                    "the {} camera is not in this build; rebuild waymark with `--features opencv`",
                    c.backend()
                )
            );
        }
    }

    /// The rendered sim camera through its config: frames at the body's sim time.
    #[cfg(feature = "opencv")]
    #[test]
    fn sim_camera_conformance() {
        use crate::sim::{Body, SimContext};
        let sim = SimContext::demo();
        let config = CameraConfig::Sim(SimCameraConfig {
            width_px: 640,
            height_px: 360,
            focal_length_px: 470.0,
            ..SimCameraConfig::default()
        });
        let err = config.open(&OpenContext::default()).err().expect("opened");
        assert!(matches!(err, CameraError::InvalidConfig { .. }), "{err}");
        let mut cam = config.open(&OpenContext::sim(&sim)).unwrap();
        let body = sim.body.clone();
        let frames = conformance::camera_conformance(cam.as_mut(), 4, |i| {
            let b = body.get();
            body.set(Body {
                stamp_s: i as f64 * 0.1,
                ..b
            });
        });
        assert_eq!(
            (frames[0].image.width(), frames[0].image.height()),
            (640, 360)
        );
        assert_eq!(frames[0].image.format(), PixelFormat::Gray8);
        assert!((frames[3].stamp_s - 0.3).abs() < 1e-12);
    }

    #[test]
    fn sim_camera_settings_are_checked() {
        assert!(SimCameraConfig::default().validate().is_ok());
        let bad = SimCameraConfig {
            focal_length_px: 0.0,
            ..SimCameraConfig::default()
        };
        assert!(matches!(
            bad.validate(),
            Err(CameraError::InvalidConfig { .. })
        ));
    }
}
