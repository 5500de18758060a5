//! Reply latency of the voice loop: from the endpoint of "take me to room one oh four"
//! to the first sample of the reply ("Room 104. Shall I take you there? …").
//!
//! Measured: the recognizer's final decoding step (`end()`, after the utterance was
//! streamed into it while it was spoken), the dialog, phrasing, and synthesis of the
//! reply — everything the CPU does after the endpoint. Not measured, because it is a
//! setting and not work: the endpointer's hangover (0.25 s by default), which is added
//! to these numbers in the README. Also: real-time factor of a whole utterance.
//!
//! Run: `cargo bench -p waymark --features pocketsphinx,espeak --bench voice`

use std::hint::black_box;
use std::time::Duration;

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use waymark_backends::sim::building::demo_building;
use waymark_voice::asr::RecognizerConfig;
use waymark_voice::asr::grammar::Grammar;
use waymark_voice::dialog::{Action, Dialog, DialogConfig, Event};
use waymark_voice::numbers::speakable;
use waymark_voice::speech::{self, SynthesizerConfig, VoiceSettings};

fn bench(c: &mut Criterion) {
    let destinations = demo_building().destinations;
    let grammar = Grammar::for_dialog(&destinations);
    let Ok(rec) = RecognizerConfig::default().open(&grammar) else {
        eprintln!("no recognizer");
        return;
    };
    let Ok(mut synth) = SynthesizerConfig::default().open() else {
        eprintln!("no synthesizer");
        return;
    };
    let Ok(mut wearer) = SynthesizerConfig::Espeak(VoiceSettings {
        voice: "en-us+m3".to_string(),
        rate_wpm: 150,
        ..VoiceSettings::default()
    })
    .open() else {
        return;
    };
    let Ok(utterance) = wearer
        .synthesize("take me to room one oh four")
        .and_then(|p| {
            p.to_16k().map_err(|e| speech::SpeakError::Speak {
                backend: "espeak",
                reason: "cannot resample".to_owned(),
                source: Some(Box::new(e)),
            })
        })
    else {
        return;
    };
    let mut padded = vec![0i16; 4000];
    padded.extend_from_slice(&utterance.samples);
    padded.extend(std::iter::repeat_n(0, 4000));

    // Set-up (streaming the utterance in) and the measured part (the endpoint on) both
    // use the recognizer.
    let rec = std::cell::RefCell::new(rec);
    let mut group = c.benchmark_group("voice");
    group
        .sample_size(20)
        .measurement_time(Duration::from_secs(8));
    group.bench_function("reply_after_endpoint", |b| {
        b.iter_batched(
            || {
                let mut r = rec.borrow_mut();
                let _ = r.begin();
                for chunk in padded.chunks(160) {
                    let _ = r.feed(chunk);
                }
                let mut dialog = Dialog::new(destinations.clone(), DialogConfig::default());
                let _ = dialog.handle(Event::Start);
                dialog
            },
            |mut dialog| {
                let heard = rec.borrow_mut().end().ok()?;
                let actions = dialog.handle(Event::Heard {
                    text: heard.text,
                    confidence: heard.confidence,
                });
                let prompt = actions.into_iter().find_map(|a| match a {
                    Action::Say(p) => Some(p),
                    _ => None,
                })?;
                let text = speakable(&dialog.phraser().say(&prompt));
                synth.synthesize(black_box(&text)).ok()
            },
            BatchSize::PerIteration,
        )
    });
    let seconds = padded.len() as f64 / 16_000.0;
    group.bench_function(format!("decode_whole_utterance_{seconds:.2}s"), |b| {
        b.iter(|| rec.borrow_mut().recognize(black_box(&padded)).ok())
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
