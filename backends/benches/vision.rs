//! Benchmark of ArUco detection + pose on a 1920×1080 grey frame: OpenCV 4.6's default
//! parameters on the full frame against our pipeline (adaptive corner refinement, with
//! and without region-of-interest tracking, and ArUco3 fast mode).
//!
//! The frame: OpenCV's ArUco sample `image-test.png` (whose ARUCO_ORIGINAL markers are
//! clutter for DICT_4X4_50) stretched to 1920×1080, with one DICT_4X4_50 marker of
//! 160 px pasted in; a flat grey frame when the sample is absent.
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
use std::path::Path;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use waymark_backends::vision::mosse::{MosseBridge, MosseConfig};
use waymark_backends::vision::opencv::core::{
    self, Mat, Point2f, Point3f, Rect, Scalar, Size, Vector,
};
use waymark_backends::vision::opencv::prelude::*;
use waymark_backends::vision::opencv::{aruco, calib3d, imgcodecs, imgproc};
use waymark_backends::vision::{
    Aruco3, Detector, DetectorConfig, Dictionary, Intrinsics, RoiConfig,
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

fn bench(c: &mut Criterion) {
    let img = frame();
    let intrinsics = Intrinsics::pinhole(1400.0, 1400.0, 960.0, 540.0);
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
        aruco::detect_markers(&img, &dict, &mut corners, &mut ids, &params, &mut rejected).unwrap();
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
        assert_eq!(ids.len(), 1, "the default pipeline must find the marker");
        poses
    };
    default_pipeline();

    let ours = |roi: bool, aruco3: bool| {
        let mut config = DetectorConfig::new(Dictionary::Dict4x4_50, len_m);
        config.roi = roi.then(RoiConfig::default);
        config.aruco3 = aruco3.then_some(Aruco3 { min_side_px: 40.0 });
        let mut d = Detector::new(config, &intrinsics).unwrap();
        // Prime the region of interest with one full-frame detection.
        assert_eq!(d.detect(&img).unwrap().len(), 1);
        d
    };

    let mut group = c.benchmark_group("aruco_1080p");
    group
        .sample_size(20)
        .measurement_time(Duration::from_secs(6));
    group.bench_function("full_frame_opencv_default", |b| {
        b.iter(|| black_box(default_pipeline()))
    });
    let mut full = ours(false, false);
    group.bench_function("full_frame_adaptive", |b| {
        b.iter(|| full.detect(black_box(&img)).unwrap())
    });
    let mut full3 = ours(false, true);
    group.bench_function("full_frame_aruco3_adaptive", |b| {
        b.iter(|| full3.detect(black_box(&img)).unwrap())
    });
    let mut roi = ours(true, false);
    group.bench_function("roi_adaptive", |b| {
        b.iter(|| {
            let found = roi.detect(black_box(&img)).unwrap();
            assert_eq!(found.len(), 1);
            found
        })
    });
    let mut roi3 = ours(true, true);
    group.bench_function("roi_aruco3_adaptive", |b| {
        b.iter(|| roi3.detect(black_box(&img)).unwrap())
    });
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
