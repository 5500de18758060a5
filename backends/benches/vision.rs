//! Benchmark of ArUco detection + pose on 1920×1080 grey frames: OpenCV 4.6's default
//! parameters on the full frame against our pipeline (adaptive corner refinement, and
//! ArUco3 fast mode), in three ways of searching:
//!
//! - `full_frame_*`: the whole frame every frame;
//! - `roi_best_case_*`: only the crop around the previous detections, every frame (the
//!   full-frame schedule off) — a best case that never finds a marker coming into view
//!   outside the crop;
//! - `roi_schedule_*`: the crop, and the whole frame every 4th frame (the default
//!   `full_frame_every_frames`) — **the realistic figure**. Timed over whole periods of
//!   the schedule (one full-frame search and three crops), reported per frame.
//!
//! Each on the same two frames:
//! - `aruco_1080p`: OpenCV's ArUco sample `image-test.png` (whose ARUCO_ORIGINAL
//!   markers are clutter for DICT_4X4_50) stretched to 1920×1080, with one DICT_4X4_50
//!   marker of 160 px pasted in; a flat grey frame when the sample is absent.
//! - `aruco_1080p_rendered`: the sim camera's rendered frame (`sim::camera::render_frame`:
//!   textured background, blur, noise) of two cuboids' faces, 20 cm markers at 3 m and
//!   2 m, 700 px apart: the tracked marker and a nearer one. The crop is the box around
//!   every marker found plus half its larger side on each side, so here it covers about
//!   three quarters of the frame.
//!
//! The `mosse` group times [`MosseBridge`] on the same frame and on a copy shifted by
//! (3, 1) px (the turret panning), with the marker's true corners.
//!
//! Run: `cargo bench -p waymark-backends --features opencv --bench vision`

#![allow(
    clippy::unwrap_used,
    reason = "a benchmark: any failure should stop it loudly"
)]

use std::hint::black_box;
use std::num::NonZeroU32;
use std::path::Path;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use waymark_backends::sim::camera::{RenderConfig, facing_scene, render_frame};
use waymark_backends::vision::mosse::{MosseBridge, MosseConfig};
use waymark_backends::vision::opencv::core::{
    self, Mat, Point2f, Point3f, Rect, Scalar, Size, Vector,
};
use waymark_backends::vision::opencv::prelude::*;
use waymark_backends::vision::opencv::{aruco, calib3d, imgcodecs, imgproc};
use waymark_backends::vision::{
    Aruco3, DEFAULT_FULL_FRAME_EVERY_FRAMES, Detector, DetectorConfig, Dictionary, Intrinsics,
    RoiConfig,
};

const W: i32 = 1920;
const H: i32 = 1080;
const SIDE_PX: i32 = 160;

fn frame() -> Mat {
    let sample =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/aruco/single/image-test.png");
    let mut img = Mat::default();
    let loaded = sample
        .to_str()
        .and_then(|p| imgcodecs::imread(p, imgcodecs::IMREAD_GRAYSCALE).ok())
        .filter(|m| !m.empty());
    match loaded {
        Some(bg) => imgproc::resize(
            &bg,
            &mut img,
            Size::new(W, H),
            0.0,
            0.0,
            imgproc::INTER_LINEAR,
        )
        .unwrap(),
        None => {
            eprintln!("{} is absent: flat background", sample.display());
            img = Mat::new_rows_cols_with_default(H, W, core::CV_8UC1, Scalar::all(110.0)).unwrap();
        }
    }
    let dict = Dictionary::Dict4x4_50.load().unwrap();
    let mut marker = Mat::default();
    aruco::draw_marker(&dict, 7, SIDE_PX, &mut marker, 1).unwrap();
    let mut tex = Mat::default();
    let q = SIDE_PX / 4;
    core::copy_make_border(
        &marker,
        &mut tex,
        q,
        q,
        q,
        q,
        core::BORDER_CONSTANT,
        Scalar::all(255.0),
    )
    .unwrap();
    let at = Rect::new(1500, 300, tex.cols(), tex.rows());
    let mut dst = Mat::roi_mut(&mut img, at).unwrap();
    tex.copy_to(&mut dst).unwrap();
    let mut blurred = Mat::default();
    imgproc::gaussian_blur_def(&img, &mut blurred, Size::new(3, 3), 0.7).unwrap();
    blurred
}

/// The sim camera's rendered 1080p frame of two 20 cm markers (ids 7 and 3), 3 m
/// ahead 0.6 m to the left and 2 m ahead 0.6 m to the right, each facing the camera.
fn rendered_frame(intrinsics: &Intrinsics) -> Mat {
    let (db, world_from_camera) = facing_scene(&[(7, 3.0, 0.6), (3, 2.0, -0.6)], 1.8);
    render_frame(
        &db,
        &world_from_camera,
        intrinsics,
        &RenderConfig::default(),
    )
    .unwrap()
}

fn bench(c: &mut Criterion) {
    let intrinsics = Intrinsics::pinhole(1400.0, 1400.0, 960.0, 540.0);
    let sample = frame();
    let rendered = rendered_frame(&intrinsics);
    // The 4.6 defaults find the sample's marker, and lose the rendered frame's 1.25×
    // prints between 1 and 4 m (see `sim::camera`); they are timed all the same.
    for (group, img, markers, by_defaults) in [
        ("aruco_1080p", &sample, 1, 1),
        ("aruco_1080p_rendered", &rendered, 2, 0),
    ] {
        bench_frame(c, group, img, (markers, by_defaults), &intrinsics);
    }
}

/// The search modes on one frame, which shows `markers.0` markers to our detector and
/// `markers.1` to OpenCV's defaults.
fn bench_frame(
    c: &mut Criterion,
    group: &str,
    img: &Mat,
    markers: (usize, usize),
    intrinsics: &Intrinsics,
) {
    let (markers, by_defaults) = markers;
    let k = intrinsics.camera_matrix_mat().unwrap();
    let len_m = 0.20;

    // OpenCV 4.6 defaults, full frame: detect, then solvePnP per marker.
    let dict = Dictionary::Dict4x4_50.load().unwrap();
    let params = aruco::DetectorParameters::create().unwrap();
    let h = (len_m / 2.0) as f32;
    let obj = Vector::from_slice(&[
        Point3f::new(-h, h, 0.0),
        Point3f::new(h, h, 0.0),
        Point3f::new(h, -h, 0.0),
        Point3f::new(-h, -h, 0.0),
    ]);
    let default_pipeline = || {
        let mut corners = Vector::<Vector<Point2f>>::new();
        let mut ids = Vector::<i32>::new();
        let mut rejected = Vector::<Vector<Point2f>>::new();
        aruco::detect_markers(img, &dict, &mut corners, &mut ids, &params, &mut rejected).unwrap();
        let mut poses = 0;
        for q in corners.iter() {
            let (mut r, mut t) = (Mat::default(), Mat::default());
            calib3d::solve_pnp(
                &obj,
                &q,
                &k,
                &Mat::default(),
                &mut r,
                &mut t,
                false,
                calib3d::SOLVEPNP_IPPE_SQUARE,
            )
            .unwrap();
            poses += 1;
        }
        poses
    };
    assert_eq!(
        default_pipeline(),
        by_defaults,
        "{group}: OpenCV's defaults"
    );

    // `every`: the full-frame schedule (`None`: no ROI mode).
    let ours = |every: Option<NonZeroU32>, aruco3: bool| {
        let mut config = DetectorConfig::new(Dictionary::Dict4x4_50, len_m);
        config.roi = every.map(|full_frame_every_frames| RoiConfig {
            full_frame_every_frames,
            ..RoiConfig::default()
        });
        config.aruco3 = aruco3.then_some(Aruco3 { min_side_px: 40.0 });
        let mut d = Detector::new(config, intrinsics).unwrap();
        // Prime the region of interest with one full-frame detection.
        assert_eq!(d.detect(img).unwrap().len(), markers);
        d
    };
    let schedule = DEFAULT_FULL_FRAME_EVERY_FRAMES;
    let period = schedule.get();

    let mut group = c.benchmark_group(group);
    group
        .sample_size(20)
        .measurement_time(Duration::from_secs(6));
    group.bench_function("full_frame_opencv_default", |b| {
        b.iter(|| black_box(default_pipeline()))
    });
    for (name, aruco3) in [("adaptive", false), ("aruco3_adaptive", true)] {
        let mut full = ours(None, aruco3);
        group.bench_function(format!("full_frame_{name}"), |b| {
            b.iter(|| {
                let found = full.detect(black_box(img)).unwrap();
                assert!(full.searched_full_frame());
                found
            })
        });
        let mut best = ours(Some(NonZeroU32::MAX), aruco3);
        group.bench_function(format!("roi_best_case_{name}"), |b| {
            b.iter(|| {
                let found = best.detect(black_box(img)).unwrap();
                assert!(!best.searched_full_frame());
                found
            })
        });
        // Whole periods of the schedule, so that each timed stretch holds exactly one
        // full-frame search per `period` frames; the time reported is per frame.
        let mut mixed = ours(Some(schedule), aruco3);
        group.bench_function(format!("roi_schedule_every_{period}_{name}"), |b| {
            b.iter_custom(|iters| {
                let frames = iters * u64::from(period);
                let mut whole = 0u64;
                let start = Instant::now();
                for _ in 0..frames {
                    black_box(mixed.detect(black_box(img)).unwrap());
                    whole += u64::from(mixed.searched_full_frame());
                }
                let elapsed = start.elapsed();
                assert_eq!(whole, iters, "one full-frame search per period");
                elapsed / period
            })
        });
    }
    group.finish();
}

/// The bench frame's marker corners (ArUco order), pixels.
fn corners() -> [[f64; 2]; 4] {
    let (x, y, s) = (1540.0, 340.0, f64::from(SIDE_PX));
    [[x, y], [x + s, y], [x + s, y + s], [x, y + s]]
}

/// `img` translated by (`dx`, `dy`) px, edges replicated.
fn shifted(img: &Mat, dx: f64, dy: f64) -> Mat {
    let m = Mat::from_slice_2d(&[[1.0, 0.0, dx], [0.0, 1.0, dy]]).unwrap();
    let mut out = Mat::default();
    imgproc::warp_affine(
        img,
        &mut out,
        &m,
        img.size().unwrap(),
        imgproc::INTER_LINEAR,
        core::BORDER_REPLICATE,
        Scalar::default(),
    )
    .unwrap();
    out
}

fn mosse(c: &mut Criterion) {
    let a = frame();
    let b = shifted(&a, 3.0, 1.0);
    let at_a = corners();
    let at_b = at_a.map(|[x, y]| [x + 3.0, y + 1.0]);
    let config = MosseConfig {
        max_bridged_frames: u32::MAX,
        reinit_every_frames: u32::MAX,
        ..MosseConfig::default()
    };

    let mut group = c.benchmark_group("mosse");
    group
        .sample_size(30)
        .measurement_time(Duration::from_secs(5));

    // A fresh initialisation: MOSSE init plus the calibration update.
    let mut fresh = MosseBridge::new(config);
    group.bench_function("start_1080p", |bench| {
        bench.iter(|| {
            fresh.reset();
            fresh.start(black_box(&a), &at_a, 7).unwrap();
        })
    });
    assert_eq!(
        fresh.tracked_id(),
        Some(7),
        "MOSSE must hold the bench marker"
    );

    // A detection that agrees with the running tracker: one update, no re-init.
    let mut kept = MosseBridge::new(config);
    kept.start(&a, &at_a, 7).unwrap();
    let inits = kept.initialisations();
    let mut flip = false;
    group.bench_function("start_agreeing_1080p", |bench| {
        bench.iter(|| {
            flip = !flip;
            let (img, at) = if flip { (&b, &at_b) } else { (&a, &at_a) };
            kept.start(black_box(img), at, 7).unwrap();
        })
    });
    assert_eq!(
        kept.initialisations(),
        inits,
        "agreeing starts must not re-init"
    );

    // Bridging: the marker moves 3.2 px between consecutive frames.
    let mut bridge = MosseBridge::new(config);
    bridge.start(&a, &at_a, 7).unwrap();
    let mut flip = false;
    group.bench_function("update_1080p", |bench| {
        bench.iter(|| {
            flip = !flip;
            let img = if flip { &b } else { &a };
            bridge.bridge(black_box(img)).unwrap().unwrap()
        })
    });
    group.finish();
}

criterion_group!(benches, bench, mosse);
criterion_main!(benches);
