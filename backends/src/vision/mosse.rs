//! MOSSE tracking that bridges the frames in which the detector misses a marker.
//!
//! ArUco detection loses a marker on some frames while the turret moves (motion blur,
//! a marker half out of view). A [`MosseBridge`] follows the last detected marker with
//! OpenCV's legacy MOSSE correlation filter (about 1 ms per update at 1080p, grey
//! input) so that the turret can keep aiming until the detector finds it again.
//!
//! Use per frame:
//!
//! - the detector found the tracked marker: [`MosseBridge::start`] with its corners
//!   (after checking [`MosseBridge::agrees`] if the id alone does not decide);
//! - it did not: [`MosseBridge::bridge`], which returns the tracker's box, or `None`
//!   once MOSSE has lost it or the bridge is older than
//!   [`MosseConfig::max_bridged_frames`].
//!
//! # Re-initialisation policy
//!
//! Initialising MOSSE costs about 4–5 ms (plus a 1 ms calibration update, below), an
//! update about 1 ms. [`MosseBridge::start`]
//! therefore re-initialises only when it has to, and otherwise *updates* the running
//! tracker on the frame (the filter keeps learning the marker, and its box follows the
//! marker on frames where the detector did see it, so the next [`MosseBridge::bridge`]
//! starts from the right place). It re-initialises when
//!
//! - no tracker runs, or it follows another id, or it was lost or expired;
//! - the update fails (MOSSE's peak-to-sidelobe ratio fell under its threshold);
//! - the updated box's centre is further than [`MosseConfig::agreement_tolerance`] ×
//!   the marker side from the detection's box centre, or its width or height differs
//!   from the detection's box by more than that (the marker came nearer or went away);
//! - [`MosseConfig::reinit_every_frames`] frames have passed since the last
//!   initialisation (the filter adapts with a learning rate of 0.2 and slowly takes on
//!   background; a periodic re-initialisation from a detection anchors it again).
//!
//! # Calibration
//!
//! OpenCV's MOSSE trains its filter on eight randomly warped (fixed seed) copies of the
//! patch, not on the patch itself, so its first update lands a few pixels off the box
//! it was given, even on the very same frame (a constant (−5, −2) px on a 160 px
//! DICT_4X4_50 marker with margin 0.2), and tracks exactly from there on. An
//! initialisation therefore runs one update on the initialisation frame (about 1 ms)
//! and keeps the difference as an offset that every reported box is corrected by.
//! When even that update loses the patch (MOSSE's peak-to-sidelobe ratio under its
//! threshold of 5.7), the bridge tracks nothing. How often that happens depends on the
//! box, and not monotonically on the margin: in the tests (a 160 px marker with a 40 px
//! white border on a random texture, fresh starts at 30 sub-pixel positions) MOSSE kept
//! the patch on 27 of 30 with margin 0.1, 15 with 0.2, 24 with 0.3, 25 with 0.4, 29
//! with 0.5, 0.75 and 1.0, and never with margin 0; hence the default margin 0.5. Box
//! edges are rounded outwards to whole pixels (fractional boxes lost more starts).
//!
//! The margin also sets the cost, since MOSSE correlates the whole box. Measured on
//! the test sequence in a release build, 2 cores at a load average of about 4: margin
//! 0.1 (a 192 px box) start 11 ms, update 1.6 ms; 0.2 (225 px) 15 ms, 2.8 ms; 0.3
//! (256 px) 15 ms, 2.9 ms; 0.5 (320 px) 26 ms, 4.4 ms; 1.0 (480 px) 77 ms, 12 ms.
//! A start includes the calibration update. A smaller margin also shrinks the search
//! window, and with it the largest motion between frames that MOSSE can follow.
//!
//! When the marker vanishes (the textured background alone), MOSSE reports it lost on
//! the first blank frame in the tests rather than drifting to a wrong box; at worst a
//! bridge ends after [`MosseConfig::max_bridged_frames`].
//!
//! The box MOSSE tracks is the axis-aligned bounding box of the corners, grown on each
//! side by [`MosseConfig::margin`] × the marker side (the mean edge length), clipped to
//! the image. MOSSE does not change the box size, so a bridged box keeps the size of
//! the last initialisation.

use opencv::core::{self, Mat, Ptr, Rect2d};
use opencv::imgproc;
use opencv::prelude::*;
use opencv::tracking::Legacy_TrackerMOSSE;

use super::{VisionError, cv};

/// How a [`MosseBridge`] builds its box, how long it bridges and when it re-initialises.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MosseConfig {
    /// Margin added on each side of the corners' bounding box, as a fraction of the
    /// marker side. Negative values count as 0.
    pub margin: f64,
    /// Most consecutive frames [`MosseBridge::bridge`] reports before it gives up.
    pub max_bridged_frames: u32,
    /// Agreement tolerance as a fraction of the marker side: used by
    /// [`MosseBridge::agrees`] and by the re-initialisation policy of
    /// [`MosseBridge::start`].
    pub agreement_tolerance: f64,
    /// Frames (starts and bridges) after an initialisation at which the next
    /// [`MosseBridge::start`] re-initialises anyway; 0 re-initialises on every start.
    pub reinit_every_frames: u32,
}

impl Default for MosseConfig {
    /// Margin 0.5 (see the module docs), 10 bridged frames, tolerance 0.25, re-initialisation every 30 frames
    /// (about one second at 30 fps).
    fn default() -> Self {
        Self {
            margin: 0.5,
            max_bridged_frames: 10,
            agreement_tolerance: 0.25,
            reinit_every_frames: 30,
        }
    }
}

/// The tracker's box on a frame where the detector missed the marker.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bridged {
    /// The marker the tracker follows.
    pub aruco_id: u32,
    /// Centre of the box, pixels.
    pub centre_px: [f64; 2],
    /// The box as `[x, y, width, height]`, pixels (`box` is a Rust keyword).
    pub bbox_px: [f64; 4],
    /// Consecutive frames bridged so far, this one included (1 on the first).
    pub frames_bridged: u32,
}

/// The running tracker and what it follows.
struct Track {
    tracker: Ptr<Legacy_TrackerMOSSE>,
    aruco_id: u32,
    /// MOSSE's own box (before the calibration offset).
    bbox: Rect2d,
    /// Added to MOSSE's box position to get the reported one; see the module docs.
    offset_px: [f64; 2],
    /// Marker side at the last detection, pixels.
    side_px: f64,
    frames_bridged: u32,
    frames_since_init: u32,
}

/// Follows one marker with MOSSE between detections; see the [module docs](self).
pub struct MosseBridge {
    config: MosseConfig,
    track: Option<Track>,
    gray: Mat,
    initialisations: u64,
}

impl std::fmt::Debug for MosseBridge {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MosseBridge")
            .field("config", &self.config)
            .field("aruco_id", &self.tracked_id())
            .field("bbox_px", &self.bbox_px())
            .field("initialisations", &self.initialisations)
            .finish()
    }
}

impl MosseBridge {
    /// A bridge that tracks nothing until [`start`](Self::start).
    pub fn new(config: MosseConfig) -> Self {
        Self {
            config,
            track: None,
            gray: Mat::default(),
            initialisations: 0,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &MosseConfig {
        &self.config
    }

    /// The marker being tracked, if any.
    pub fn tracked_id(&self) -> Option<u32> {
        self.track.as_ref().map(|t| t.aruco_id)
    }

    /// The tracker's current box (calibrated) as `[x, y, width, height]`, pixels.
    pub fn bbox_px(&self) -> Option<[f64; 4]> {
        self.track.as_ref().map(|t| {
            let b = shifted(&t.bbox, t.offset_px);
            [b.x, b.y, b.width, b.height]
        })
    }

    /// How many times a MOSSE tracker was initialised (for tests and statistics).
    pub fn initialisations(&self) -> u64 {
        self.initialisations
    }

    /// Stops tracking; the next [`start`](Self::start) initialises a new tracker.
    pub fn reset(&mut self) {
        self.track = None;
    }

    /// The detector found marker `aruco_id` at `corners` (ArUco order, pixels) on
    /// `image` (grey, BGR or BGRA): follows it from here. Initialises a MOSSE tracker or
    /// updates the running one, following the policy in the [module docs](self).
    ///
    /// # Errors
    ///
    /// [`VisionError::OpenCv`] when OpenCV fails (an empty image) or MOSSE refuses the
    /// box (corners outside the image); the bridge then tracks nothing. When MOSSE
    /// loses the patch on its calibration update (module docs) this returns `Ok` and
    /// the bridge tracks nothing ([`tracked_id`](Self::tracked_id) is `None`).
    /// [`VisionError::InvalidConfig`] for an image with 2 or more than 4 channels.
    pub fn start(
        &mut self,
        image: &Mat,
        corners: &[[f64; 2]; 4],
        aruco_id: u32,
    ) -> Result<(), VisionError> {
        let side_px = mean_side(corners);
        let wanted = self.box_around(corners, side_px, image.cols(), image.rows());
        let gray = grey(image, &mut self.gray)?;
        let tolerance_px = self.config.agreement_tolerance * side_px;
        let reinit_every = self.config.reinit_every_frames;
        let max_bridged = self.config.max_bridged_frames;
        if let Some(track) = self.track.as_mut()
            && track.aruco_id == aruco_id
            && track.frames_bridged <= max_bridged
            && track.frames_since_init < reinit_every
        {
            let mut bbox = track.bbox;
            let found = track
                .tracker
                .update(gray, &mut bbox)
                .map_err(cv("updating the MOSSE tracker"))?;
            if found && close(&shifted(&bbox, track.offset_px), &wanted, tolerance_px) {
                track.bbox = bbox;
                track.side_px = side_px;
                track.frames_bridged = 0;
                track.frames_since_init += 1;
                return Ok(());
            }
        }
        self.track = None;
        let mut tracker = Legacy_TrackerMOSSE::create().map_err(cv("creating a MOSSE tracker"))?;
        let ok = tracker
            .init(gray, wanted)
            .map_err(cv("initialising the MOSSE tracker"))?;
        self.initialisations += 1;
        if !ok {
            return Err(VisionError::OpenCv {
                what: "initialising the MOSSE tracker",
                source: opencv::Error::new(
                    core::StsBadArg,
                    format!("MOSSE refused the box {wanted:?}"),
                ),
            });
        }
        // Calibration: MOSSE's first update is off by a constant (module docs).
        let mut bbox = wanted;
        let found = tracker
            .update(gray, &mut bbox)
            .map_err(cv("updating the MOSSE tracker"))?;
        if !found {
            tracing::debug!(
                aruco_id,
                ?wanted,
                "MOSSE lost the patch it was initialised on"
            );
            return Ok(());
        }
        let ([wx, wy], [bx, by]) = (centre(&wanted), centre(&bbox));
        self.track = Some(Track {
            tracker,
            aruco_id,
            bbox,
            offset_px: [wx - bx, wy - by],
            side_px,
            frames_bridged: 0,
            frames_since_init: 0,
        });
        Ok(())
    }

    /// The detector did not find the tracked marker on `image`: updates MOSSE and
    /// returns its box, or `None` when nothing is tracked, MOSSE lost the marker, or
    /// the bridge would exceed [`MosseConfig::max_bridged_frames`]. After `None` the
    /// bridge tracks nothing until the next [`start`](Self::start).
    ///
    /// # Errors
    ///
    /// [`VisionError::OpenCv`] when OpenCV fails (an empty image, a frame of another
    /// size); [`VisionError::InvalidConfig`] for an image with 2 or more than 4
    /// channels. The track is kept: a retry with a good frame may succeed.
    pub fn bridge(&mut self, image: &Mat) -> Result<Option<Bridged>, VisionError> {
        let Some(track) = self.track.as_mut() else {
            return Ok(None);
        };
        if track.frames_bridged >= self.config.max_bridged_frames {
            self.track = None;
            return Ok(None);
        }
        let gray = grey(image, &mut self.gray)?;
        let mut bbox = track.bbox;
        let found = track
            .tracker
            .update(gray, &mut bbox)
            .map_err(cv("updating the MOSSE tracker"))?;
        if !found {
            self.track = None;
            return Ok(None);
        }
        track.bbox = bbox;
        track.frames_bridged += 1;
        track.frames_since_init += 1;
        let bbox = shifted(&bbox, track.offset_px);
        Ok(Some(Bridged {
            aruco_id: track.aruco_id,
            centre_px: centre(&bbox),
            bbox_px: [bbox.x, bbox.y, bbox.width, bbox.height],
            frames_bridged: track.frames_bridged,
        }))
    }

    /// Whether a detection at `corners` is where the tracker's box is: the centres are
    /// within [`MosseConfig::agreement_tolerance`] × the detection's marker side
    /// (mean edge length). `false` when nothing is tracked.
    pub fn agrees(&self, corners: &[[f64; 2]; 4]) -> bool {
        let Some(track) = self.track.as_ref() else {
            return false;
        };
        let [cx, cy] = centre(&shifted(&track.bbox, track.offset_px));
        let [dx, dy] = corners_centre(corners);
        let tolerance_px = self.config.agreement_tolerance * mean_side(corners);
        (cx - dx).hypot(cy - dy) <= tolerance_px
    }

    /// Bounding box of the corners plus the margin, clipped to a `cols`×`rows` image.
    fn box_around(&self, corners: &[[f64; 2]; 4], side_px: f64, cols: i32, rows: i32) -> Rect2d {
        let m = self.config.margin.max(0.0) * side_px;
        let (mut x0, mut y0) = (f64::INFINITY, f64::INFINITY);
        let (mut x1, mut y1) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
        for [x, y] in corners {
            x0 = x0.min(*x);
            y0 = y0.min(*y);
            x1 = x1.max(*x);
            y1 = y1.max(*y);
        }
        let x0 = (x0 - m).floor().max(0.0);
        let y0 = (y0 - m).floor().max(0.0);
        let x1 = (x1 + m).ceil().min(f64::from(cols));
        let y1 = (y1 + m).ceil().min(f64::from(rows));
        Rect2d::new(x0, y0, (x1 - x0).max(0.0), (y1 - y0).max(0.0))
    }
}

/// `image` as grey: itself when it has one channel, else converted into `buf`.
fn grey<'a>(image: &'a Mat, buf: &'a mut Mat) -> Result<&'a Mat, VisionError> {
    let code = match image.channels() {
        1 => return Ok(image),
        3 => imgproc::COLOR_BGR2GRAY,
        4 => imgproc::COLOR_BGRA2GRAY,
        n => {
            return Err(VisionError::InvalidConfig(format!(
                "images must have 1, 3 or 4 channels, got {n}"
            )));
        }
    };
    imgproc::cvt_color_def(image, buf, code).map_err(cv("converting to grey"))?;
    Ok(buf)
}

/// `r` moved by `offset_px`.
fn shifted(r: &Rect2d, [dx, dy]: [f64; 2]) -> Rect2d {
    Rect2d::new(r.x + dx, r.y + dy, r.width, r.height)
}

/// Whether two boxes have centres within `tolerance_px` and sizes within it too.
fn close(a: &Rect2d, b: &Rect2d, tolerance_px: f64) -> bool {
    let [ax, ay] = centre(a);
    let [bx, by] = centre(b);
    (ax - bx).hypot(ay - by) <= tolerance_px
        && (a.width - b.width).abs() <= tolerance_px
        && (a.height - b.height).abs() <= tolerance_px
}

fn centre(r: &Rect2d) -> [f64; 2] {
    [r.x + r.width / 2.0, r.y + r.height / 2.0]
}

fn corners_centre(c: &[[f64; 2]; 4]) -> [f64; 2] {
    let x = c.iter().map(|p| p[0]).sum::<f64>() / 4.0;
    let y = c.iter().map(|p| p[1]).sum::<f64>() / 4.0;
    [x, y]
}

/// Mean length of the quadrilateral's four edges, pixels.
fn mean_side(c: &[[f64; 2]; 4]) -> f64 {
    (0..4)
        .map(|i| {
            let (p, q) = (c[i], c[(i + 1) % 4]);
            (q[0] - p[0]).hypot(q[1] - p[1])
        })
        .sum::<f64>()
        / 4.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::Dictionary;
    use opencv::aruco;
    use opencv::core::{Rect, Scalar, Size};

    const W: i32 = 1920;
    const H: i32 = 1080;
    const SIDE: i32 = 160;
    const BORDER: i32 = 40;
    /// Top-left corner of the black square on frame 0, and the motion per frame.
    const X0: f64 = 600.0;
    const Y0: f64 = 400.0;
    const DX: f64 = 3.3;
    const DY: f64 = 1.2;

    /// A blurred pseudo-random texture (deterministic), 1080p grey.
    fn background() -> Mat {
        let mut state: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut data = Vec::with_capacity((W * H) as usize);
        for _ in 0..W * H {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            data.push(60 + (state % 120) as u8);
        }
        let raw = Mat::new_rows_cols_with_data(H, W, &data).unwrap();
        let mut out = Mat::default();
        imgproc::gaussian_blur_def(&raw, &mut out, Size::new(0, 0), 2.0).unwrap();
        out
    }

    /// Marker 7 of DICT_4X4_50 with a white border, pasted with its black square's
    /// top-left at `(x, y)` (sub-pixel: the fraction by a linear warp of the marker);
    /// lightly blurred. Returns the frame and the true corners.
    fn frame(bg: &Mat, x: f64, y: f64) -> (Mat, [[f64; 2]; 4]) {
        let dict = Dictionary::Dict4x4_50.load().unwrap();
        let mut marker = Mat::default();
        aruco::draw_marker(&dict, 7, SIDE, &mut marker, 1).unwrap();
        let mut tex = Mat::default();
        core::copy_make_border(
            &marker,
            &mut tex,
            BORDER,
            BORDER,
            BORDER,
            BORDER,
            core::BORDER_CONSTANT,
            Scalar::all(255.0),
        )
        .unwrap();
        let (xi, yi) = (x.floor(), y.floor());
        let shift = Mat::from_slice_2d(&[[1.0, 0.0, x - xi], [0.0, 1.0, y - yi]]).unwrap();
        let mut moved = Mat::default();
        imgproc::warp_affine(
            &tex,
            &mut moved,
            &shift,
            Size::new(tex.cols() + 1, tex.rows() + 1),
            imgproc::INTER_LINEAR,
            core::BORDER_CONSTANT,
            Scalar::all(255.0),
        )
        .unwrap();
        let mut img = bg.try_clone().unwrap();
        let at = Rect::new(
            xi as i32 - BORDER,
            yi as i32 - BORDER,
            moved.cols(),
            moved.rows(),
        );
        let mut dst = Mat::roi_mut(&mut img, at).unwrap();
        moved.copy_to(&mut dst).unwrap();
        let mut blurred = Mat::default();
        imgproc::gaussian_blur_def(&img, &mut blurred, Size::new(3, 3), 0.7).unwrap();
        let s = f64::from(SIDE);
        (blurred, [[x, y], [x + s, y], [x + s, y + s], [x, y + s]])
    }

    fn sequence(n: u32) -> Vec<(Mat, [[f64; 2]; 4])> {
        let bg = background();
        (0..n)
            .map(|i| frame(&bg, X0 + DX * f64::from(i), Y0 + DY * f64::from(i)))
            .collect()
    }

    fn error_px(b: &Bridged, truth: &[[f64; 2]; 4]) -> f64 {
        let [tx, ty] = corners_centre(truth);
        (b.centre_px[0] - tx).hypot(b.centre_px[1] - ty)
    }

    /// Bridges 30 frames of a marker moving 3.5 px per frame (max frames raised to 30).
    #[test]
    fn bridges_a_moving_marker_within_5_px() {
        let frames = sequence(30);
        let mut bridge = MosseBridge::new(MosseConfig {
            max_bridged_frames: 30,
            ..MosseConfig::default()
        });
        bridge.start(&frames[0].0, &frames[0].1, 7).unwrap();
        let mut worst = 0.0_f64;
        for (i, (img, truth)) in frames.iter().enumerate().skip(1) {
            let b = bridge
                .bridge(img)
                .unwrap()
                .unwrap_or_else(|| panic!("lost on frame {i}"));
            assert_eq!(b.aruco_id, 7);
            assert_eq!(b.frames_bridged as usize, i);
            let e = error_px(&b, truth);
            worst = worst.max(e);
            assert!(e <= 5.0, "frame {i}: centre error {e:.2} px");
        }
        eprintln!("worst centre error {worst:.2} px");
        assert_eq!(bridge.initialisations(), 1);
    }

    #[test]
    fn agrees_with_the_true_corners_only() {
        let frames = sequence(6);
        let mut bridge = MosseBridge::new(MosseConfig::default());
        assert!(!bridge.agrees(&frames[0].1), "nothing tracked yet");
        bridge.start(&frames[0].0, &frames[0].1, 7).unwrap();
        for (img, _) in &frames[1..] {
            bridge.bridge(img).unwrap().unwrap();
        }
        let truth = frames[5].1;
        assert!(bridge.agrees(&truth));
        let away = truth.map(|[x, y]| [x + 100.0, y]);
        assert!(!bridge.agrees(&away));
    }

    #[test]
    fn gives_up_after_max_frames_until_the_next_start() {
        let frames = sequence(12);
        let mut bridge = MosseBridge::new(MosseConfig::default());
        bridge.start(&frames[0].0, &frames[0].1, 7).unwrap();
        for (img, _) in &frames[1..=10] {
            assert!(bridge.bridge(img).unwrap().is_some());
        }
        assert_eq!(bridge.bridge(&frames[11].0).unwrap(), None);
        assert_eq!(bridge.tracked_id(), None);
        // A fresh detection starts a new bridge.
        bridge.start(&frames[11].0, &frames[11].1, 7).unwrap();
        assert_eq!(
            bridge
                .bridge(&frames[11].0)
                .unwrap()
                .unwrap()
                .frames_bridged,
            1
        );
    }

    /// Fresh starts on 30 sub-pixel positions: with the default margin MOSSE keeps
    /// the patch on nearly all (29 of 30 when written; see the module docs).
    #[test]
    fn fresh_starts_hold_on_most_sub_pixel_positions() {
        let frames = sequence(31);
        let mut held = 0;
        for pair in frames.windows(2) {
            let mut bridge = MosseBridge::new(MosseConfig::default());
            bridge.start(&pair[0].0, &pair[0].1, 7).unwrap();
            if let Some(b) = bridge.bridge(&pair[1].0).unwrap() {
                assert!(error_px(&b, &pair[1].1) <= 5.0, "{b:?}");
                held += 1;
            }
        }
        eprintln!("held {held}/30");
        assert!(held >= 27, "held {held}/30");
    }

    /// Without a bridge there is nothing to report.
    #[test]
    fn bridge_without_start_is_none() {
        let mut bridge = MosseBridge::new(MosseConfig::default());
        assert_eq!(bridge.bridge(&background()).unwrap(), None);
    }

    /// The marker disappears (the textured background alone): MOSSE must not report a
    /// box away from where the marker was, and the bridge ends by max frames at latest.
    #[test]
    fn marker_gone_ends_the_bridge() {
        let frames = sequence(2);
        let bg = background();
        let mut bridge = MosseBridge::new(MosseConfig::default());
        bridge.start(&frames[0].0, &frames[0].1, 7).unwrap();
        bridge.bridge(&frames[1].0).unwrap().unwrap();
        let truth = frames[1].1;
        let mut reported = 0;
        while let Some(b) = bridge.bridge(&bg).unwrap() {
            reported += 1;
            assert!(
                error_px(&b, &truth) <= f64::from(SIDE) * 0.25,
                "a box away from the vanished marker: {b:?}"
            );
        }
        eprintln!("bridged {reported} blank frames before giving up");
        assert!(reported < 10);
        assert_eq!(bridge.tracked_id(), None);
    }

    /// The same sequence in BGR, starting on each detection as a caller would: the
    /// running tracker is updated, not re-initialised.
    #[test]
    fn bgr_input_and_start_updates_instead_of_reinitialising() {
        let frames = sequence(8);
        let mut bridge = MosseBridge::new(MosseConfig::default());
        for (i, (img, truth)) in frames.iter().enumerate() {
            let mut bgr = Mat::default();
            imgproc::cvt_color_def(img, &mut bgr, imgproc::COLOR_GRAY2BGR).unwrap();
            if i % 2 == 0 {
                bridge.start(&bgr, truth, 7).unwrap();
            } else {
                let b = bridge.bridge(&bgr).unwrap().unwrap();
                assert!(error_px(&b, truth) <= 5.0, "frame {i}: {b:?}");
                assert_eq!(b.frames_bridged, 1);
            }
        }
        assert_eq!(bridge.initialisations(), 1);
    }

    /// A detection far from the tracker's box, or of another id, re-initialises.
    #[test]
    fn start_reinitialises_on_disagreement_or_new_id() {
        let frames = sequence(2);
        let mut bridge = MosseBridge::new(MosseConfig::default());
        bridge.start(&frames[0].0, &frames[0].1, 7).unwrap();
        bridge.start(&frames[1].0, &frames[1].1, 7).unwrap();
        assert_eq!(bridge.initialisations(), 1);
        // The marker jumped (the turret slewed): 300 px right, 100 px down.
        let (jumped, away) = frame(&background(), X0 + 300.0, Y0 + 100.0);
        bridge.start(&jumped, &away, 7).unwrap();
        assert_eq!(bridge.initialisations(), 2);
        assert!(bridge.agrees(&away));
        assert!(!bridge.agrees(&frames[1].1));
        bridge.start(&jumped, &away, 8).unwrap();
        assert_eq!(bridge.initialisations(), 3);
        assert_eq!(bridge.tracked_id(), Some(8));
    }

    #[test]
    fn periodic_reinitialisation() {
        let frames = sequence(4);
        let mut bridge = MosseBridge::new(MosseConfig {
            reinit_every_frames: 2,
            ..MosseConfig::default()
        });
        for (img, truth) in &frames {
            bridge.start(img, truth, 7).unwrap();
        }
        // init, update, update, init (2 frames since the first init).
        assert_eq!(bridge.initialisations(), 2);
    }

    /// Margin 0: the box holds the bare marker and MOSSE loses it on its own frame.
    #[test]
    fn bare_marker_without_margin_is_not_tracked() {
        let frames = sequence(1);
        let mut bridge = MosseBridge::new(MosseConfig {
            margin: 0.0,
            ..MosseConfig::default()
        });
        bridge.start(&frames[0].0, &frames[0].1, 7).unwrap();
        assert_eq!(bridge.tracked_id(), None);
        assert_eq!(bridge.bridge(&frames[0].0).unwrap(), None);
    }

    #[test]
    fn empty_image_is_an_error() {
        let mut bridge = MosseBridge::new(MosseConfig::default());
        let corners = [[10.0, 10.0], [50.0, 10.0], [50.0, 50.0], [10.0, 50.0]];
        assert!(bridge.start(&Mat::default(), &corners, 7).is_err());
        assert_eq!(bridge.tracked_id(), None);
    }
}
