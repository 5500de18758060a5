//! Benchmark of the rendered sim camera: one 1920×1080 frame of a 20 cm marker at 3 m
//! (30° yaw) and at 1 m (face-on, the largest patch), 4× supersampled.
//!
//! Run: `cargo bench -p waymark-backends --features opencv --bench render`

#![allow(
    clippy::unwrap_used,
    reason = "a benchmark: any failure should stop it loudly"
)]

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use waymark_backends::sim::camera::{AccuracyConfig, RenderConfig, render_frame};
use waymark_maps::markers::{Cuboid, Face, MarkerDb, world_from_face};
use waymark_maps::pose::Pose3;

fn scene(distance_m: f64, yaw_deg: f64) -> (MarkerDb, Pose3) {
    let cuboid = Cuboid {
        id: 1,
        position: nalgebra::Point3::new(0.0, 0.0, 2.5),
        half_depth_m: 0.125,
        faces: vec![Face {
            aruco_id: 7,
            normal_yaw_rad: yaw_deg.to_radians(),
        }],
    };
    let centre = world_from_face(&cuboid, &cuboid.faces[0])
        .translation
        .vector;
    let eye = centre + nalgebra::Vector3::new(distance_m, 0.0, 0.0);
    // Looking along −x: optical x = +y (right), y = −z (down), z = −x (forward).
    let r = nalgebra::Matrix3::new(0.0, 0.0, -1.0, 1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
    let rotation = nalgebra::UnitQuaternion::from_rotation_matrix(
        &nalgebra::Rotation3::from_matrix_unchecked(r),
    );
    let db = MarkerDb {
        id_reuse_separation_m: None,
        dictionary: "DICT_4X4_50".into(),
        marker_length_m: 0.20,
        cuboids: vec![cuboid],
    };
    (
        db,
        Pose3::from_parts(nalgebra::Translation3::from(eye), rotation),
    )
}

fn bench(c: &mut Criterion) {
    let intrinsics = AccuracyConfig::default().intrinsics;
    let cfg = RenderConfig::default();
    let mut group = c.benchmark_group("render 1080p");
    group
        .sample_size(20)
        .measurement_time(Duration::from_secs(5));
    for (name, d, yaw) in [("3 m, 30°", 3.0, 30.0), ("1 m, face-on", 1.0, 0.0)] {
        let (db, cam) = scene(d, yaw);
        group.bench_function(name, |b| {
            b.iter(|| black_box(render_frame(&db, &cam, &intrinsics, &cfg).unwrap()))
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
