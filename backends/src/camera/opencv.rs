//! The `opencv` camera: OpenCV `VideoCapture` of a device index (`/dev/videoN`), a video
//! file, or an image sequence such as `session/frame_%04d.png` (OpenCV's `CAP_IMAGES`),
//! so that a recorded session replays through exactly the code that runs live.
//!
//! A reader thread owns the capture and hands frames over, so that
//! [`Camera::grab`] can give up after [`OpenCvCameraConfig::stall_timeout_s`] (0.5 s by
//! default) instead of blocking inside the driver: a camera that stops delivering is
//! reported as [`CameraError::Stalled`]. From a device the newest frame wins (older
//! ones are dropped, so a slow consumer never sees a stale queue); from a file every
//! frame is delivered in order.
//!
//! Frames keep the `Mat` OpenCV decoded ([`Image::from_mat`]), and [`Image::to_mat`]
//! hands it to the detector without a copy.

use std::borrow::Cow;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use opencv::core::{self, Mat, Vec3b};
use opencv::prelude::*;
use opencv::{imgproc, videoio};

use super::{
    Camera, CameraError, CameraSource, Frame, Image, OpenCvCameraConfig, PixelFormat, Pixels,
    SourceError,
};
use crate::vision::VisionError;

impl Image {
    /// An image that keeps an OpenCV `Mat`: 8-bit grey (`CV_8UC1`) or BGR (`CV_8UC3`)
    /// as it is, BGRA converted to BGR, a non-continuous `Mat` (a region of another)
    /// copied. Any other type is [`VisionError::UnsupportedImage`].
    pub fn from_mat(mat: Mat) -> Result<Self, VisionError> {
        let unsupported = |reason: String| VisionError::UnsupportedImage { reason };
        if mat.empty() {
            return Err(unsupported("the image is empty".to_owned()));
        }
        let mat = match mat.typ() {
            core::CV_8UC1 | core::CV_8UC3 => mat,
            core::CV_8UC4 => {
                let mut bgr = Mat::default();
                imgproc::cvt_color_def(&mat, &mut bgr, imgproc::COLOR_BGRA2BGR)
                    .map_err(crate::vision::cv("converting BGRA to BGR"))?;
                bgr
            }
            t => {
                return Err(unsupported(format!(
                    "OpenCV type {t} is not 8-bit grey, BGR or BGRA"
                )));
            }
        };
        let mat = if mat.is_continuous() {
            mat
        } else {
            mat.try_clone()
                .map_err(crate::vision::cv("copying a region of an image"))?
        };
        let (width, height) = (
            u32::try_from(mat.cols()).unwrap_or(0),
            u32::try_from(mat.rows()).unwrap_or(0),
        );
        let format = if mat.channels() == 1 {
            PixelFormat::Gray8
        } else {
            PixelFormat::Bgr8
        };
        Ok(Self {
            width,
            height,
            format,
            pixels: Pixels::Mat(mat),
        })
    }

    /// The image as an OpenCV `Mat`: the one it holds (no copy), or a copy of its bytes.
    pub fn to_mat(&self) -> Result<Cow<'_, Mat>, VisionError> {
        match &self.pixels {
            Pixels::Mat(m) => Ok(Cow::Borrowed(m)),
            Pixels::Bytes(bytes) => {
                let (rows, cols) = (
                    i32::try_from(self.height).unwrap_or(i32::MAX),
                    i32::try_from(self.width).unwrap_or(i32::MAX),
                );
                let view = match self.format {
                    PixelFormat::Gray8 => Mat::new_rows_cols_with_bytes::<u8>(rows, cols, bytes),
                    PixelFormat::Bgr8 => Mat::new_rows_cols_with_bytes::<Vec3b>(rows, cols, bytes),
                }
                .map_err(crate::vision::cv("wrapping image bytes"))?;
                let owned = view
                    .try_clone()
                    .map_err(crate::vision::cv("copying image bytes"))?;
                Ok(Cow::Owned(owned))
            }
        }
    }
}

/// What the reader thread did last.
enum Slot {
    Empty,
    Frame(Frame),
    End { frames: u64 },
    Failed(SourceError),
}

struct Shared {
    slot: Mutex<Slot>,
    changed: Condvar,
    stop: AtomicBool,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, Slot> {
        // A panic while holding the lock leaves a valid `Slot`; carry on.
        self.slot.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// What a frame reader produced.
pub(crate) enum Read {
    Frame(Mat),
    /// Nothing this time (a device hiccup); try again.
    Nothing,
    End,
}

/// The blocking side of a camera, run on the reader thread.
pub(crate) trait Reader: Send + 'static {
    fn read(&mut self) -> Result<Read, opencv::Error>;
}

struct CvReader {
    cap: videoio::VideoCapture,
    live: bool,
}

impl Reader for CvReader {
    fn read(&mut self) -> Result<Read, opencv::Error> {
        let mut m = Mat::default();
        let ok = self.cap.read(&mut m)?;
        if ok && !m.empty() {
            Ok(Read::Frame(m))
        } else if self.live {
            std::thread::sleep(Duration::from_millis(2));
            Ok(Read::Nothing)
        } else {
            Ok(Read::End)
        }
    }
}

/// A camera through OpenCV `VideoCapture` (or any blocking reader), with stall
/// detection.
pub struct OpenCvCamera {
    name: String,
    shared: Arc<Shared>,
    stall_timeout: Duration,
    /// The origin of a live device's stamps (`None` for files and image sequences).
    host_origin: Option<Instant>,
}

impl OpenCvCamera {
    /// Opens a camera; device frames are stamped relative to now.
    pub fn open(config: &OpenCvCameraConfig) -> Result<Self, CameraError> {
        Self::open_with_origin(config, Instant::now())
    }

    /// Opens a camera; device frames are stamped in seconds since `origin` (pass the
    /// run's clock origin so that stamps agree with the rest of the system).
    pub fn open_with_origin(
        config: &OpenCvCameraConfig,
        origin: Instant,
    ) -> Result<Self, CameraError> {
        let name = config.source.to_string();
        let fail = |reason: &str| CameraError::Open {
            reason: reason.to_owned(),
            camera: name.clone(),
            source: None,
        };
        let cv_fail = |reason: &str| {
            let name = name.clone();
            let reason = reason.to_owned();
            move |e: opencv::Error| CameraError::Open {
                reason,
                camera: name,
                source: Some(Arc::new(e)),
            }
        };
        if !(config.stall_timeout_s > 0.0 && config.stall_timeout_s.is_finite()) {
            return Err(CameraError::InvalidConfig {
                reason: format!(
                    "stall_timeout_s must be a positive number of seconds, got {}",
                    config.stall_timeout_s
                ),
            });
        }
        if let Some(f) = config.fps_hz
            && !(f > 0.0 && f.is_finite())
        {
            return Err(CameraError::InvalidConfig {
                reason: format!("fps_hz must be a positive rate, got {f}"),
            });
        }
        let (cap, live) = match &config.source {
            CameraSource::Device(i) => (
                videoio::VideoCapture::new(*i, videoio::CAP_ANY)
                    .map_err(cv_fail("OpenCV cannot open the device"))?,
                true,
            ),
            CameraSource::File(p) | CameraSource::Images(p) => {
                let api = if matches!(config.source, CameraSource::Images(_)) {
                    let dir = p.parent().filter(|d| !d.as_os_str().is_empty());
                    if dir.is_some_and(|d| !d.is_dir()) {
                        return Err(fail("no such directory"));
                    }
                    videoio::CAP_IMAGES
                } else {
                    if !p.is_file() {
                        return Err(fail("no such file"));
                    }
                    videoio::CAP_ANY
                };
                let s = p.to_str().ok_or_else(|| fail("the path is not UTF-8"))?;
                (
                    videoio::VideoCapture::from_file(s, api)
                        .map_err(cv_fail("OpenCV cannot open it"))?,
                    false,
                )
            }
        };
        if !cap.is_opened().map_err(cv_fail("OpenCV cannot open it"))? {
            return Err(fail(if live {
                "OpenCV cannot open the device"
            } else {
                "OpenCV cannot open it: no frames, or no backend reads this format"
            }));
        }
        let stamp = if live {
            Stamp::Host(origin)
        } else {
            let reported = cap.get(videoio::CAP_PROP_FPS).unwrap_or(0.0);
            let fps = match config.fps_hz {
                Some(f) => f,
                None if reported > 0.0 && reported.is_finite() => reported,
                None => {
                    tracing::debug!(camera = %name, "no frame rate in the file; stamping at 30 Hz");
                    30.0
                }
            };
            Stamp::Rate(fps)
        };
        let mut camera = Self::spawn(
            name,
            Box::new(CvReader { cap, live }),
            stamp,
            config.stall_timeout_s,
        )?;
        if let Stamp::Host(origin) = stamp {
            camera.host_origin = Some(origin);
        }
        Ok(camera)
    }

    /// Runs any blocking reader behind the stall detection (tests use a reader that
    /// hangs).
    pub(crate) fn spawn(
        name: String,
        mut reader: Box<dyn Reader>,
        stamp: Stamp,
        stall_timeout_s: f64,
    ) -> Result<Self, CameraError> {
        let shared = Arc::new(Shared {
            slot: Mutex::new(Slot::Empty),
            changed: Condvar::new(),
            stop: AtomicBool::new(false),
        });
        let theirs = Arc::clone(&shared);
        let thread_name = format!("camera {name}");
        let live = matches!(stamp, Stamp::Host(_));
        std::thread::Builder::new()
            .name(thread_name)
            .spawn(move || {
                let mut index = 0u64;
                while !theirs.stop.load(Ordering::Relaxed) {
                    let outcome = reader.read();
                    let stamp_s = match stamp {
                        Stamp::Host(origin) => origin.elapsed().as_secs_f64(),
                        Stamp::Rate(fps) => index as f64 / fps,
                    };
                    let mut slot = theirs.lock();
                    match outcome {
                        Ok(Read::Frame(mat)) => {
                            let image = match Image::from_mat(mat) {
                                Ok(image) => image,
                                Err(e) => {
                                    *slot = Slot::Failed(Arc::new(e));
                                    theirs.changed.notify_all();
                                    return;
                                }
                            };
                            if !live {
                                // Files: every frame, in order.
                                while matches!(*slot, Slot::Frame(_))
                                    && !theirs.stop.load(Ordering::Relaxed)
                                {
                                    slot = theirs
                                        .changed
                                        .wait(slot)
                                        .unwrap_or_else(|p| p.into_inner());
                                }
                            }
                            *slot = Slot::Frame(Frame {
                                image,
                                stamp_s,
                                index,
                            });
                            index += 1;
                        }
                        Ok(Read::Nothing) => continue,
                        Ok(Read::End) => {
                            while matches!(*slot, Slot::Frame(_))
                                && !theirs.stop.load(Ordering::Relaxed)
                            {
                                slot = theirs.changed.wait(slot).unwrap_or_else(|p| p.into_inner());
                            }
                            *slot = Slot::End { frames: index };
                            theirs.changed.notify_all();
                            return;
                        }
                        Err(e) => {
                            // Files: the frame before the failure is still delivered.
                            while !live
                                && matches!(*slot, Slot::Frame(_))
                                && !theirs.stop.load(Ordering::Relaxed)
                            {
                                slot = theirs.changed.wait(slot).unwrap_or_else(|p| p.into_inner());
                            }
                            *slot = Slot::Failed(Arc::new(e));
                            theirs.changed.notify_all();
                            return;
                        }
                    }
                    theirs.changed.notify_all();
                }
            })
            .map_err(|e| CameraError::Open {
                reason: "cannot start the reader thread".to_owned(),
                camera: name.clone(),
                source: Some(Arc::new(e)),
            })?;
        Ok(OpenCvCamera {
            name,
            shared,
            stall_timeout: Duration::from_secs_f64(stall_timeout_s),
            host_origin: None,
        })
    }
}

/// How frames are stamped.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Stamp {
    /// Host monotonic clock at grab, seconds since the origin.
    Host(Instant),
    /// `index / fps`.
    Rate(f64),
}

impl Camera for OpenCvCamera {
    fn name(&self) -> &str {
        &self.name
    }

    fn clock_s(&self) -> Option<f64> {
        self.host_origin.map(|o| o.elapsed().as_secs_f64())
    }

    fn grab(&mut self) -> Result<Frame, CameraError> {
        let start = Instant::now();
        let deadline = start + self.stall_timeout;
        let mut slot = self.shared.lock();
        loop {
            match std::mem::replace(&mut *slot, Slot::Empty) {
                Slot::Frame(f) => {
                    self.shared.changed.notify_all();
                    return Ok(f);
                }
                Slot::End { frames } => {
                    *slot = Slot::End { frames };
                    return Err(CameraError::EndOfStream {
                        frames,
                        camera: self.name.clone(),
                    });
                }
                Slot::Failed(source) => {
                    *slot = Slot::Failed(Arc::clone(&source));
                    return Err(CameraError::Failed {
                        source,
                        camera: self.name.clone(),
                    });
                }
                Slot::Empty => {}
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(CameraError::Stalled {
                    waited_s: (now - start).as_secs_f64(),
                    camera: self.name.clone(),
                });
            }
            slot = self
                .shared
                .changed
                .wait_timeout(slot, deadline - now)
                .map(|(g, _)| g)
                .unwrap_or_else(|p| p.into_inner().0);
        }
    }
}

impl Drop for OpenCvCamera {
    fn drop(&mut self) {
        // The reader thread notices at its next frame and releases the capture; a
        // reader stuck in the driver is left behind rather than blocking the drop.
        self.shared.stop.store(true, Ordering::Relaxed);
        self.shared.changed.notify_all();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::conformance::camera_conformance;
    use crate::camera::{CameraConfig, CameraSource};
    use crate::open::OpenContext;
    use opencv::core::{CV_8UC1, Scalar};
    use opencv::imgcodecs;

    fn write_sequence(dir: &std::path::Path, n: usize) {
        for i in 0..n {
            let img =
                Mat::new_rows_cols_with_default(48, 64, CV_8UC1, Scalar::all((i * 40) as f64))
                    .unwrap();
            let p = dir.join(format!("frame_{i:04}.png"));
            assert!(imgcodecs::imwrite_def(p.to_str().unwrap(), &img).unwrap());
        }
    }

    fn images(path: std::path::PathBuf) -> OpenCvCameraConfig {
        OpenCvCameraConfig {
            source: CameraSource::Images(path),
            ..OpenCvCameraConfig::default()
        }
    }

    #[test]
    fn replays_a_png_sequence_with_stamps_then_ends() {
        let dir = tempfile::tempdir().unwrap();
        write_sequence(dir.path(), 5);
        let mut config = images(dir.path().join("frame_%04d.png"));
        config.fps_hz = Some(10.0);
        let mut cam = OpenCvCamera::open(&config).unwrap();
        assert!(cam.name().ends_with("frame_%04d.png"));
        for i in 0..5u64 {
            let f = cam.grab().unwrap();
            assert_eq!(f.index, i);
            assert!((f.stamp_s - i as f64 / 10.0).abs() < 1e-12);
            assert_eq!((f.image.width(), f.image.height()), (64, 48));
            assert_eq!(f.image.format(), PixelFormat::Gray8);
            assert_eq!(f.image.bytes()[10 * 64 + 10], (i * 40) as u8);
            let mat = f.image.to_mat().unwrap();
            assert!(matches!(mat, Cow::Borrowed(_)), "copied the frame");
            assert_eq!(*mat.at_2d::<u8>(10, 10).unwrap(), (i * 40) as u8);
        }
        let end = cam.grab().unwrap_err();
        assert!(
            matches!(end, CameraError::EndOfStream { frames: 5, .. }),
            "{end}"
        );
        // It stays ended.
        assert!(matches!(cam.grab(), Err(CameraError::EndOfStream { .. })));
    }

    #[test]
    fn opencv_camera_conformance_on_a_recorded_sequence() {
        let dir = tempfile::tempdir().unwrap();
        write_sequence(dir.path(), 6);
        let config = CameraConfig::Opencv(images(dir.path().join("frame_%04d.png")));
        let mut cam = config.open(&OpenContext::default()).unwrap();
        let frames = camera_conformance(cam.as_mut(), 6, |_| {});
        assert_eq!(frames.len(), 6);
    }

    /// The suite on a real camera: `cargo test -p waymark-backends --features opencv --
    /// --ignored real_camera`.
    #[test]
    #[ignore = "needs a camera on /dev/video0"]
    fn real_camera_conformance() {
        let config = CameraConfig::Opencv(OpenCvCameraConfig::default());
        let mut cam = config.open(&OpenContext::default()).unwrap();
        camera_conformance(cam.as_mut(), 30, |_| {});
    }

    #[test]
    fn bytes_and_mats_convert_both_ways() {
        let bytes: Vec<u8> = (0..4 * 3 * 3).map(|v| v as u8).collect();
        let img = Image::new(4, 3, PixelFormat::Bgr8, bytes.clone()).unwrap();
        let mat = img.to_mat().unwrap();
        assert_eq!((mat.cols(), mat.rows(), mat.typ()), (4, 3, core::CV_8UC3));
        let back = Image::from_mat(mat.into_owned()).unwrap();
        assert_eq!(back.bytes(), bytes.as_slice());
        let bgra = Mat::new_rows_cols_with_default(2, 2, core::CV_8UC4, Scalar::all(9.0)).unwrap();
        let img = Image::from_mat(bgra).unwrap();
        assert_eq!(img.format(), PixelFormat::Bgr8);
        assert_eq!(img.bytes(), [9; 12]);
        let float =
            Mat::new_rows_cols_with_default(2, 2, core::CV_32FC1, Scalar::all(0.0)).unwrap();
        let err = Image::from_mat(float).unwrap_err();
        assert!(matches!(err, VisionError::UnsupportedImage { .. }), "{err}");
        assert!(matches!(
            Image::from_mat(Mat::default()),
            Err(VisionError::UnsupportedImage { .. })
        ));
    }

    #[test]
    fn missing_paths_are_named_and_bad_settings_refused() {
        let dir = tempfile::tempdir().unwrap();
        let err = OpenCvCamera::open(&images(dir.path().join("absent/frame_%04d.png")))
            .err()
            .unwrap();
        assert!(matches!(err, CameraError::Open { .. }), "{err}");
        assert!(err.to_string().contains("absent"), "{err}");

        let err = OpenCvCamera::open(&images(dir.path().join("frame_%04d.png")))
            .err()
            .unwrap();
        assert!(err.to_string().contains("frame_%04d.png"), "{err}");

        let video = OpenCvCameraConfig {
            source: CameraSource::File(dir.path().join("missing.avi")),
            ..OpenCvCameraConfig::default()
        };
        let err = OpenCvCamera::open(&video).err().unwrap();
        assert!(err.to_string().contains("missing.avi"), "{err}");

        for bad in [
            OpenCvCameraConfig {
                fps_hz: Some(0.0),
                ..images(dir.path().join("frame_%04d.png"))
            },
            OpenCvCameraConfig {
                stall_timeout_s: f64::NAN,
                ..images(dir.path().join("frame_%04d.png"))
            },
        ] {
            let err = OpenCvCamera::open(&bad).err().unwrap();
            assert!(matches!(err, CameraError::InvalidConfig { .. }), "{err}");
        }
    }

    /// Delivers `n` frames, then hangs as an unplugged USB camera can.
    struct Hangs {
        left: u32,
        release: Arc<AtomicBool>,
    }

    fn tiny() -> Mat {
        Mat::new_rows_cols_with_default(2, 2, CV_8UC1, Scalar::all(0.0)).unwrap()
    }

    impl Reader for Hangs {
        fn read(&mut self) -> Result<Read, opencv::Error> {
            if self.left > 0 {
                self.left -= 1;
                return Ok(Read::Frame(tiny()));
            }
            while !self.release.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(5));
            }
            Ok(Read::End)
        }
    }

    #[test]
    fn a_hanging_camera_is_reported_stalled_within_half_a_second() {
        let release = Arc::new(AtomicBool::new(false));
        let reader = Hangs {
            left: 2,
            release: Arc::clone(&release),
        };
        let mut cam = OpenCvCamera::spawn(
            "test camera".into(),
            Box::new(reader),
            Stamp::Host(Instant::now()),
            0.5,
        )
        .unwrap();
        let first = cam.grab().unwrap();
        // Live: the newest frame wins, so the first grab may already see frame 1.
        assert!(first.index <= 1);
        assert!(first.stamp_s >= 0.0);
        if first.index == 0 {
            assert_eq!(cam.grab().unwrap().index, 1);
        }
        let t = Instant::now();
        let err = cam.grab().unwrap_err();
        let waited = t.elapsed().as_secs_f64();
        assert!(matches!(err, CameraError::Stalled { .. }), "{err}");
        assert!((0.45..1.0).contains(&waited), "waited {waited} s");
        assert!(err.to_string().contains("test camera"), "{err}");
        release.store(true, Ordering::Relaxed);
    }

    /// Fails after one frame, as a driver error would.
    struct Breaks(bool);

    impl Reader for Breaks {
        fn read(&mut self) -> Result<Read, opencv::Error> {
            if std::mem::replace(&mut self.0, true) {
                Err(opencv::Error::new(core::StsError, "the driver went away"))
            } else {
                Ok(Read::Frame(tiny()))
            }
        }
    }

    #[test]
    fn a_failed_read_keeps_the_library_error_as_the_source() {
        let mut cam = OpenCvCamera::spawn(
            "broken".into(),
            Box::new(Breaks(false)),
            Stamp::Rate(10.0),
            0.5,
        )
        .unwrap();
        cam.grab().unwrap();
        for _ in 0..2 {
            let err = cam.grab().unwrap_err();
            assert!(matches!(err, CameraError::Failed { .. }), "{err}");
            let source = std::error::Error::source(&err).expect("no source");
            assert!(
                source.to_string().contains("the driver went away"),
                "{source}"
            );
        }
    }
}
