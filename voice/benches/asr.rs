//! PocketSphinx decoding speed on the fixtures (`tests/fixtures/wav`).
//!
//! `cargo bench -p waymark-voice --features pocketsphinx --bench asr`. Prints the CPU
//! real-time factor (decoder thread CPU time / audio time) over every fixture, then
//! measures with criterion: decoding one utterance whole, and the latency of `end()`
//! after an utterance was streamed in 100 ms chunks (what the wearer waits for after
//! the endpoint). Goal: real-time factor ≤ 0.2.

#[path = "../tests/asr_common/mod.rs"]
mod asr_common;

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use waymark_voice::asr::pocketsphinx::PocketSphinx;
use waymark_voice::asr::{Grammar, PocketSphinxConfig, Recognizer};
use waymark_voice::audio::wav;

/// CPU time of this thread so far (Linux `/proc/thread-self/schedstat`).
fn thread_cpu() -> Option<Duration> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: u64 = s.split_whitespace().next()?.parse().ok()?;
    Some(Duration::from_nanos(ns))
}

fn recognizer() -> Option<PocketSphinx> {
    let grammar = Grammar::for_dialog(&asr_common::demo_destinations());
    PocketSphinx::new(&PocketSphinxConfig::default(), &grammar).ok()
}

fn real_time_factor() {
    let Some(mut r) = recognizer() else {
        eprintln!("no PocketSphinx model; skipping");
        return;
    };
    let clips: Vec<Vec<i16>> = asr_common::manifest()
        .iter()
        .filter_map(|f| wav::read_16k(&f.file).ok().map(|p| p.samples))
        .collect();
    let audio_s: f64 = clips.iter().map(|c| c.len() as f64 / 16_000.0).sum();
    let (cpu0, wall0) = (thread_cpu(), Instant::now());
    for c in &clips {
        let _ = black_box(r.recognize(c));
    }
    let wall = wall0.elapsed().as_secs_f64();
    let cpu = match (cpu0, thread_cpu()) {
        (Some(a), Some(b)) => (b - a).as_secs_f64(),
        _ => f64::NAN,
    };
    println!(
        "{} fixtures, {audio_s:.1} s of audio: CPU {cpu:.2} s (real-time factor {:.3}), wall {wall:.2} s ({:.3})",
        clips.len(),
        cpu / audio_s,
        wall / audio_s
    );
}

fn bench(c: &mut Criterion) {
    real_time_factor();
    let Some(mut r) = recognizer() else {
        return;
    };
    let file = asr_common::fixtures_dir().join("en-us-130-take-me-to-room-one-oh-four-clean.wav");
    let Ok(pcm) = wav::read_16k(&file) else {
        return;
    };
    let samples = pcm.samples;
    c.bench_function("decode take-me-to-room-104 (3.2 s) whole", |b| {
        b.iter(|| black_box(r.recognize(black_box(&samples))))
    });
    c.bench_function("end() after streaming take-me-to-room-104", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                let _ = r.begin();
                for chunk in samples.chunks(1600) {
                    let _ = r.feed(chunk);
                }
                let t = Instant::now();
                let _ = black_box(r.end());
                total += t.elapsed();
            }
            total
        })
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(Duration::from_secs(5));
    targets = bench
}
criterion_main!(benches);
