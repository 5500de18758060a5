//! The rig's latency in its hardware-in-the-loop simulation, one 1080p frame at a time on
//! the demo corridor (the wearer walking at 1 m/s, 15 frames per second):
//!
//! - `render`: the rendered camera alone (the simulation's cost; a real rig grabs instead);
//! - `poll`: one `aruco` localizer poll — render, OpenCV detection with the ROI schedule
//!   (the whole frame every 4th frame), the marker tracker, the turret command;
//! - `pose → prompt`: the navigation session taking that pose and deciding what to say.
//!
//! Frame → pose is `poll` − `render`; frame → movement prompt adds `pose → prompt`. The
//! p50/p95 of every sample are printed after criterion's own figures.
//!
//! Run: `cargo bench -p waymark --features opencv --bench rig`

#![allow(
    clippy::unwrap_used,
    reason = "a benchmark: any failure should stop it loudly"
)]

use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use waymark_backends::OpenContext;
use waymark_backends::camera::{CameraConfig, SimCameraConfig};
use waymark_backends::localizer::LocalizerConfig;
use waymark_backends::sim::{Body, SimContext};
use waymark_maps::pose::pose2;
use waymark_pipeline::session::{Input, NavigationSession, SessionConfig};

/// The wearer's pose at frame `i`: along the demo corridor (3 → 19 m) and back, turning
/// round at each end.
fn body_at(i: u64) -> Body {
    let t = i as f64 / 15.0;
    let leg = t % 32.0;
    let (x, heading) = if leg < 16.0 {
        (3.0 + leg, 0.0)
    } else {
        (19.0 - (leg - 16.0), std::f64::consts::PI)
    };
    Body {
        pose: pose2(x, 1.075, heading),
        stamp_s: t,
    }
}

fn percentiles(name: &str, mut v: Vec<Duration>) {
    v.sort();
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize].as_secs_f64() * 1e3;
    println!(
        "{name}: p50 {:.2} ms, p95 {:.2} ms over {} samples",
        at(0.5),
        at(0.95),
        v.len()
    );
}

fn bench(c: &mut Criterion) {
    let sim = SimContext::demo();
    let markers = sim.world.markers.clone();
    let ctx = OpenContext {
        sim: Some(&sim),
        markers: Some(&markers),
        rig: waymark_maps::survey::RigGeometry::default(),
    };
    let mut group = c.benchmark_group("rig 1080p");
    group
        .sample_size(30)
        .measurement_time(Duration::from_secs(10));

    let mut camera = CameraConfig::Sim(SimCameraConfig::default())
        .open(&ctx)
        .unwrap();
    let (mut i, mut render) = (0u64, Vec::new());
    group.bench_function("render", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                sim.body.set(body_at(i));
                i += 1;
                let t0 = Instant::now();
                std::hint::black_box(camera.grab().unwrap());
                let e = t0.elapsed();
                render.push(e);
                total += e;
            }
            total
        })
    });

    let config: LocalizerConfig = serde_json::from_str(
        r#"{"backend":"aruco","camera":{"backend":"sim"},"turret":{"backend":"sim"}}"#,
    )
    .unwrap();
    // The walk starts again (the sim turret runs on the body's clock, which must not go
    // back after it opened).
    sim.body.set(body_at(0));
    let mut localizer = config.open(&ctx).unwrap();
    let (mut j, mut poll, mut poses) = (0u64, Vec::new(), Vec::new());
    group.bench_function("poll (render + detect + track)", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                let body = body_at(j);
                j += 1;
                sim.body.set(body);
                let t0 = Instant::now();
                let pose = localizer.poll(body.stamp_s).unwrap();
                let e = t0.elapsed();
                poll.push(e);
                poses.extend(pose);
                total += e;
            }
            total
        })
    });

    // The session guiding along the corridor towards room 104, fed those poses.
    let bundle = waymark_pipeline::site::demo_bundle(&Default::default());
    let mut session = NavigationSession::new(&bundle, &SessionConfig::default());
    let heard = |text: &str| Input::Heard {
        text: text.to_owned(),
        confidence: 0.9,
    };
    let mut first = poses[0];
    first.stamp_s = 0.1;
    session.handle(0.0, Input::Start);
    session.handle(0.1, Input::Pose(first));
    session.handle(0.2, heard("take me to room one oh four"));
    let routed = session.handle(0.3, heard("yes"));
    assert!(
        routed
            .iter()
            .any(|o| matches!(o, waymark_pipeline::session::Output::Routed(_))),
        "the session is not guiding: {routed:?}"
    );
    let mut prompts = Vec::new();
    let mut k = 0usize;
    let mut session_said = 0usize;
    group.bench_function("pose → prompt (session)", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                let mut p = poses[k % poses.len()];
                // Stamps move on, so that every pose is fresh and new.
                p.stamp_s = 0.4 + k as f64 / 15.0;
                k += 1;
                let t0 = Instant::now();
                let mut out = session.handle(p.stamp_s, Input::Pose(p));
                out.extend(session.handle(p.stamp_s, Input::Tick { speaking: false }));
                let e = t0.elapsed();
                session_said += out
                    .iter()
                    .filter(|o| matches!(o, waymark_pipeline::session::Output::Say(_)))
                    .count();
                prompts.push(e);
                total += e;
            }
            total
        })
    });
    group.finish();
    percentiles("render", render);
    percentiles("poll (render + detect + track)", poll);
    let micros = |mut v: Vec<Duration>| {
        v.sort();
        let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize].as_secs_f64() * 1e6;
        println!(
            "pose → prompt: p50 {:.1} µs, p95 {:.1} µs over {} samples",
            at(0.5),
            at(0.95),
            v.len()
        );
    };
    micros(prompts);
    println!("the session said {} prompts over the poses", session_said);
    println!(
        "{} poses from {j} polls ({:.0} %)",
        poses.len(),
        100.0 * poses.len() as f64 / j as f64
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
