//! Synthesis time with libespeak-ng: a short and a long prompt, and synthesis plus
//! resampling to 16 kHz (what the loopback tests feed the recognizers).
//!
//! `cargo bench -p waymark-voice --features espeak --bench speech`

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use waymark_voice::speech::espeak::EspeakSynthesizer;
use waymark_voice::speech::{Synthesizer, VoiceSettings};

const SHORT: &str = "Stop.";
const LONG: &str = "Room 104. Shall I take you there? Say yes or no.";

fn bench(c: &mut Criterion) {
    let Ok(mut s) = EspeakSynthesizer::new(&VoiceSettings::default()) else {
        eprintln!("libespeak-ng could not start; nothing to measure");
        return;
    };
    let mut g = c.benchmark_group("espeak");
    g.bench_function("synthesize short", |b| {
        b.iter(|| s.synthesize(black_box(SHORT)).map(|p| p.samples.len()))
    });
    g.bench_function("synthesize long", |b| {
        b.iter(|| s.synthesize(black_box(LONG)).map(|p| p.samples.len()))
    });
    g.bench_function("synthesize long + resample to 16 kHz", |b| {
        b.iter(|| {
            s.synthesize(black_box(LONG))
                .ok()
                .and_then(|p| p.to_16k().ok())
                .map(|p| p.samples.len())
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
