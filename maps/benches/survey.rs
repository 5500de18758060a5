//! Benchmark of the survey solver on the simulated loop (a 20 m × 10 m ring of 12
//! cuboids, about 1 600 face observations, 12 transitions and 26 sightings): the whole
//! [`solve`] (chain, edges, pose graph, trajectories), and on a ring of 120 cuboids
//! (ten times the perimeter) to see the dense pose graph grow.
//!
//! Run: `cargo bench -p waymark-maps --bench survey`

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use waymark_maps::survey::synthetic::{LoopScenario, simulate_loop};
use waymark_maps::survey::{SurveyConfig, solve};

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("survey");
    group.measurement_time(Duration::from_secs(5));
    let big = LoopScenario {
        width_m: 200.0,
        depth_m: 100.0,
        cuboids: 120,
        ..LoopScenario::default()
    };
    for (name, scenario) in [("ring_12", LoopScenario::default()), ("ring_120", big)] {
        let survey = simulate_loop(&scenario, 1);
        group.throughput(Throughput::Elements(survey.observations.len() as u64));
        let cfg = SurveyConfig::default();
        group.bench_function(name, |b| {
            b.iter(|| {
                black_box(solve(
                    &survey.templates,
                    &survey.observations,
                    &survey.transitions,
                    &survey.rig,
                    &survey.truth.dictionary,
                    survey.truth.marker_length_m,
                    &cfg,
                ))
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
