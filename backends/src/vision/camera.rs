//! Cameras: a source of timestamped frames.
//!
//! [`OpenCvCamera`] reads OpenCV `VideoCapture`: a device index (`/dev/videoN`), a video
//! file, or an image sequence such as `session/frame_%04d.png` (OpenCV's `CAP_IMAGES`),
//! so that a recorded session replays through exactly the code that runs live.
//!
//! A reader thread owns the capture and hands frames over, so that
//! [`Camera::grab`] can give up after [`CaptureConfig::stall_timeout_s`] (0.5 s by
//! default) instead of blocking inside the driver: a camera that stops delivering is
//! reported as [`CameraError::Stalled`]. From a device the newest frame wins (older
//! ones are dropped, so a slow consumer never sees a stale queue); from a file every
//! frame is delivered in order.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use opencv::core::Mat;
use opencv::prelude::*;
use opencv::videoio;

/// One image from a camera.
#[derive(Debug)]
pub struct Frame {
    /// The image as OpenCV delivered it: BGR (3 channels) or grey (1 channel).
    pub image: Mat,
    /// When the frame was taken, seconds: for a device the host's monotonic clock at
    /// grab, relative to the camera's clock origin; for a file, `index / fps`.
    pub stamp_s: f64,
    /// 0 for the first frame delivered by the source, then +1 per frame read (a device
    /// may skip numbers when a slow consumer lets frames be dropped).
    pub index: u64,
}

/// A source of frames.
///
/// `Send`, so a localizer can run it on its own thread.
pub trait Camera: Send {
    /// The camera's name, for logs and errors (the device or the path).
    fn name(&self) -> &str;

    /// The next frame; blocks at most the stall timeout.
    fn grab(&mut self) -> Result<Frame, CameraError>;
}

/// Why a camera gave no frame.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CameraError {
    /// The device or file cannot be opened (absent, busy, unsupported format).
    /// Retrying may help for a device that is being plugged in; not for a missing file.
    #[error("cannot open camera: {reason}: {camera}")]
    Open {
        /// What went wrong.
        reason: String,
        /// The device or path.
        camera: String,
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
    /// OpenCV failed while reading. The reader has stopped; retrying does not help:
    /// reopen the camera.
    #[error("camera failed: {reason}: {camera}")]
    Failed {
        /// OpenCV's message.
        reason: String,
        /// The device or path.
        camera: String,
    },
}

/// What to open.
#[derive(Clone, Debug, PartialEq)]
pub enum CaptureSource {
    /// A camera device by index (`0` is `/dev/video0`).
    Device(i32),
    /// A video file (through FFmpeg or GStreamer: frames come as BGR).
    File(std::path::PathBuf),
    /// An image sequence with a printf pattern, `dir/frame_%04d.png` (grey PNGs come
    /// back grey).
    Images(std::path::PathBuf),
}

impl std::fmt::Display for CaptureSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CaptureSource::Device(i) => write!(f, "camera device {i}"),
            CaptureSource::File(p) | CaptureSource::Images(p) => write!(f, "{}", p.display()),
        }
    }
}

/// How to open a camera.
#[derive(Clone, Debug, PartialEq)]
pub struct CaptureConfig {
    /// What to open.
    pub source: CaptureSource,
    /// Frame rate for file stamps (`index / fps_hz`). `None`: the rate the file
    /// reports, else 30 Hz. Ignored for devices, which are stamped by the host clock.
    pub fps_hz: Option<f64>,
    /// How long [`Camera::grab`] waits before reporting [`CameraError::Stalled`].
    pub stall_timeout_s: f64,
}

impl CaptureConfig {
    /// A source with the default stall timeout of 0.5 s.
    pub fn new(source: CaptureSource) -> Self {
        CaptureConfig {
            source,
            fps_hz: None,
            stall_timeout_s: 0.5,
        }
    }
}

/// What the reader thread did last.
enum Slot {
    Empty,
    Frame(Frame),
    End { frames: u64 },
    Failed(String),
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
    fn read(&mut self) -> Result<Read, String>;
}

struct CvReader {
    cap: videoio::VideoCapture,
    live: bool,
}

impl Reader for CvReader {
    fn read(&mut self) -> Result<Read, String> {
        let mut m = Mat::default();
        let ok = self.cap.read(&mut m).map_err(|e| e.message)?;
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
}

impl OpenCvCamera {
    /// Opens a camera; device frames are stamped relative to now.
    pub fn open(config: &CaptureConfig) -> Result<Self, CameraError> {
        Self::open_with_origin(config, Instant::now())
    }

    /// Opens a camera; device frames are stamped in seconds since `origin` (pass the
    /// run's clock origin so that stamps agree with the rest of the system).
    pub fn open_with_origin(config: &CaptureConfig, origin: Instant) -> Result<Self, CameraError> {
        let name = config.source.to_string();
        let fail = |reason: String| CameraError::Open {
            reason,
            camera: name.clone(),
        };
        if !(config.stall_timeout_s > 0.0 && config.stall_timeout_s.is_finite()) {
            return Err(fail(format!(
                "stall timeout must be positive, got {} s",
                config.stall_timeout_s
            )));
        }
        let (cap, live) = match &config.source {
            CaptureSource::Device(i) => (
                videoio::VideoCapture::new(*i, videoio::CAP_ANY).map_err(|e| fail(e.message))?,
                true,
            ),
            CaptureSource::File(p) | CaptureSource::Images(p) => {
                let api = if matches!(config.source, CaptureSource::Images(_)) {
                    let dir = p.parent().filter(|d| !d.as_os_str().is_empty());
                    if dir.is_some_and(|d| !d.is_dir()) {
                        return Err(fail("no such directory".into()));
                    }
                    videoio::CAP_IMAGES
                } else {
                    if !p.is_file() {
                        return Err(fail("no such file".into()));
                    }
                    videoio::CAP_ANY
                };
                let s = p
                    .to_str()
                    .ok_or_else(|| fail("the path is not UTF-8".into()))?;
                (
                    videoio::VideoCapture::from_file(s, api).map_err(|e| fail(e.message))?,
                    false,
                )
            }
        };
        if !cap.is_opened().map_err(|e| fail(e.message))? {
            return Err(fail(if live {
                "OpenCV cannot open the device".into()
            } else {
                "OpenCV cannot open it (no frames, or no backend reads this format)".into()
            }));
        }
        let stamp = if live {
            Stamp::Host(origin)
        } else {
            let reported = cap.get(videoio::CAP_PROP_FPS).unwrap_or(0.0);
            let fps = match config.fps_hz {
                Some(f) if f > 0.0 && f.is_finite() => f,
                Some(f) => return Err(fail(format!("fps must be positive, got {f}"))),
                None if reported > 0.0 && reported.is_finite() => reported,
                None => {
                    tracing::debug!(camera = %name, "no frame rate in the file; stamping at 30 Hz");
                    30.0
                }
            };
            Stamp::Rate(fps)
        };
        Self::spawn(
            name,
            Box::new(CvReader { cap, live }),
            stamp,
            config.stall_timeout_s,
        )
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
                        Ok(Read::Frame(image)) => {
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
                        Err(reason) => {
                            *slot = Slot::Failed(reason);
                            theirs.changed.notify_all();
                            return;
                        }
                    }
                    theirs.changed.notify_all();
                }
            })
            .map_err(|e| CameraError::Open {
                reason: format!("cannot start the reader thread ({e})"),
                camera: name.clone(),
            })?;
        Ok(OpenCvCamera {
            name,
            shared,
            stall_timeout: Duration::from_secs_f64(stall_timeout_s),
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
                Slot::Failed(reason) => {
                    *slot = Slot::Failed(reason.clone());
                    return Err(CameraError::Failed {
                        reason,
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

    #[test]
    fn replays_a_png_sequence_with_stamps_then_ends() {
        let dir = tempfile::tempdir().unwrap();
        write_sequence(dir.path(), 5);
        let mut config =
            CaptureConfig::new(CaptureSource::Images(dir.path().join("frame_%04d.png")));
        config.fps_hz = Some(10.0);
        let mut cam = OpenCvCamera::open(&config).unwrap();
        assert!(cam.name().ends_with("frame_%04d.png"));
        for i in 0..5u64 {
            let f = cam.grab().unwrap();
            assert_eq!(f.index, i);
            assert!((f.stamp_s - i as f64 / 10.0).abs() < 1e-12);
            assert_eq!((f.image.cols(), f.image.rows()), (64, 48));
            assert_eq!(f.image.channels(), 1);
            assert_eq!(*f.image.at_2d::<u8>(10, 10).unwrap(), (i * 40) as u8);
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
    fn missing_paths_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let images = dir.path().join("absent/frame_%04d.png");
        let err = OpenCvCamera::open(&CaptureConfig::new(CaptureSource::Images(images)))
            .err()
            .unwrap();
        assert!(matches!(err, CameraError::Open { .. }), "{err}");
        assert!(err.to_string().contains("absent"), "{err}");

        let empty = dir.path().join("frame_%04d.png");
        let err = OpenCvCamera::open(&CaptureConfig::new(CaptureSource::Images(empty)))
            .err()
            .unwrap();
        assert!(err.to_string().contains("frame_%04d.png"), "{err}");

        let video = dir.path().join("missing.avi");
        let err = OpenCvCamera::open(&CaptureConfig::new(CaptureSource::File(video)))
            .err()
            .unwrap();
        assert!(err.to_string().contains("missing.avi"), "{err}");
    }

    /// Delivers `n` frames, then hangs as an unplugged USB camera can.
    struct Hangs {
        left: u32,
        release: Arc<AtomicBool>,
    }

    impl Reader for Hangs {
        fn read(&mut self) -> Result<Read, String> {
            if self.left > 0 {
                self.left -= 1;
                return Ok(Read::Frame(Mat::default()));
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
}
