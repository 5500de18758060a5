//! Benchmark of scan integration (the paper's mapping with known poses): synthetic
//! URG-04LX scans (682 beams over 240°, 0.352° apart) at 20 cells/m with the 3.5 m clip,
//! taken along a walk through a 30 m × 12 m room with pillars. Goal: ≥ 1000 scans/s on
//! one core.
//!
//! Run: `cargo bench -p waymark-maps --bench mapping`

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use waymark_maps::mapping::{Mapper, MappingConfig};
use waymark_maps::pose::{Pose2, pose2};
use waymark_maps::scan::Scan2;

const BEAMS: usize = 682;
const SCANS: usize = 500;

/// Range from `(x, y)` along `angle` to the walls of the room `[0, 30] × [0, 12]` or a
/// pillar (circles of radius 0.3 m every 5 m along y = 6), up to 5.6 m (the URG's range).
fn cast(x: f64, y: f64, angle: f64) -> f32 {
    let (dy, dx) = angle.sin_cos();
    let mut t = f64::INFINITY;
    for (wall, d, o) in [(0.0, dx, x), (30.0, dx, x), (0.0, dy, y), (12.0, dy, y)] {
        if d.abs() > 1e-12 {
            let s = (wall - o) / d;
            if s > 0.0 {
                t = t.min(s);
            }
        }
    }
    for k in 1..6 {
        let (cx, cy, r) = (k as f64 * 5.0, 6.0, 0.3);
        let (fx, fy) = (x - cx, y - cy);
        let b = fx * dx + fy * dy;
        let c = fx * fx + fy * fy - r * r;
        let disc = b * b - c;
        if disc >= 0.0 {
            let s = -b - disc.sqrt();
            if s > 0.0 {
                t = t.min(s);
            }
        }
    }
    if t > 5.6 { f32::INFINITY } else { t as f32 }
}

/// The scans of a walk along the room, with a NaN now and then.
fn scans() -> Vec<(Scan2, Pose2, f64)> {
    let inc = 240f64.to_radians() / (BEAMS - 1) as f64;
    (0..SCANS)
        .map(|k| {
            let s = k as f64 / SCANS as f64;
            let pose = pose2(1.0 + 27.0 * s, 3.0 + 6.0 * (s * 6.0).sin().abs(), s * 4.0);
            let ranges = (0..BEAMS)
                .map(|i| {
                    if (i * 7 + k) % 97 == 0 {
                        f32::NAN
                    } else {
                        let a = pose.rotation.angle() - 120f64.to_radians() + i as f64 * inc;
                        cast(pose.translation.x, pose.translation.y, a)
                    }
                })
                .collect();
            let scan = Scan2 {
                angle_min_rad: -120f64.to_radians(),
                angle_increment_rad: inc,
                ranges_m: ranges,
            };
            (scan, pose, k as f64 * 0.1)
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let data = scans();
    let mut group = c.benchmark_group("mapping");
    group.throughput(Throughput::Elements(SCANS as u64));
    group.measurement_time(Duration::from_secs(8));
    group.sample_size(20);
    group.bench_function("integrate_682_beams_20cpm", |b| {
        b.iter(|| {
            let Ok(mut m) = Mapper::new(MappingConfig::default()) else {
                return;
            };
            for (scan, pose, t) in &data {
                let _ = black_box(m.integrate(scan, pose, *t));
            }
            black_box(m.stats());
        })
    });
    // The same, plus the export to the paper's 100/50/0/−1 grid.
    group.bench_function("integrate_and_export", |b| {
        b.iter(|| {
            let Ok(mut m) = Mapper::new(MappingConfig::default()) else {
                return;
            };
            for (scan, pose, t) in &data {
                let _ = black_box(m.integrate(scan, pose, *t));
            }
            black_box(m.to_occupancy_grid());
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
