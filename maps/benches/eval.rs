//! Benchmark of the map evaluation (threshold, thin, ICP, ADNN/RMSE): a synthetic office
//! of 30 m × 20 m at 20 cells/m (`synth::office_grid`) against a copy whose origin is
//! shifted by 1.3 m and turned by 100° (so the cell centres are the same rigid motion
//! of the truth's), with the global ICP initialisation and with ICP from a guess.
//!
//! Run: `cargo bench -p waymark-maps --bench eval`

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use waymark_maps::eval::{Alignment, EvalConfig, evaluate};
use waymark_maps::pose::Pose2;
use waymark_maps::synth::office_grid;

fn bench(c: &mut Criterion) {
    let truth = office_grid(600, 400, 5);
    let mut built = truth.clone();
    built.origin = [1.3, -0.7, 100f64.to_radians()];
    let mut group = c.benchmark_group("eval");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(10));
    group.bench_function("office_30x20m_global", |b| {
        b.iter(|| evaluate(black_box(&built), black_box(&truth), &EvalConfig::default()))
    });
    let guess = truth.world_from_grid() * built.world_from_grid().inverse();
    let cfg = EvalConfig {
        alignment: Alignment::FromGuess(guess * Pose2::new([0.2, -0.1].into(), 0.05)),
        ..EvalConfig::default()
    };
    group.bench_function("office_30x20m_from_guess", |b| {
        b.iter(|| evaluate(black_box(&built), black_box(&truth), &cfg))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
