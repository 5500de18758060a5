//! libespeak-ng synthesis (feature `espeak`): the prompts render, rates and voices work,
//! errors are clear, two threads can synthesise at once, and WAVs round-trip.
#![cfg(feature = "espeak")]

use waymark_voice::audio::wav;
use waymark_voice::speech::conformance::synthesizer_conformance;
use waymark_voice::speech::espeak::EspeakSynthesizer;
use waymark_voice::speech::{
    AudioOutput, SpeakError, SpeakerConfig, Synthesizer, SynthesizerConfig, TextSpeakerConfig,
    VoiceSettings,
};

const PROMPTS: [&str; 3] = [
    "Stop.",
    "Turn slowly left.",
    "Room 104. Shall I take you there? Say yes or no.",
];

/// libespeak-ng adds a little randomness (the output differs by a few samples from call
/// to call), so audio is compared by length, to 2 %.
fn close(a: usize, b: usize) -> bool {
    (a as f64 - b as f64).abs() <= 0.02 * b as f64
}

#[allow(clippy::unwrap_used)] // a test helper
fn synth(voice: &str, rate_wpm: u32) -> EspeakSynthesizer {
    EspeakSynthesizer::new(&VoiceSettings {
        voice: voice.to_owned(),
        rate_wpm,
        ..VoiceSettings::default()
    })
    .unwrap()
}

#[test]
fn prompts_render_with_sensible_durations() {
    let mut s = synth("en-us", 160);
    let mut last = 0.0;
    for text in PROMPTS {
        let pcm = s.synthesize(text).unwrap();
        assert_eq!(pcm.sample_rate, 22_050);
        let d = pcm.duration_s();
        assert!((0.2..6.0).contains(&d), "{text:?}: {d} s");
        assert!(pcm.rms() > 0.01, "{text:?} is silent");
        assert!(d > last, "longer text, longer audio: {text:?}");
        last = d;
    }
}

#[test]
fn higher_rate_is_shorter() {
    let text = PROMPTS[2];
    let slow = synth("en-us", 120).synthesize(text).unwrap().duration_s();
    let normal = synth("en-us", 160).synthesize(text).unwrap().duration_s();
    let fast = synth("en-us", 320).synthesize(text).unwrap().duration_s();
    assert!(slow > normal && normal > fast, "{slow} {normal} {fast}");
}

#[test]
fn voices_switch_and_differ() {
    let text = PROMPTS[1];
    let us = synth("en-us", 160).synthesize(text).unwrap();
    let mut s = synth("en-us", 160);
    s.set_voice("en-gb-x-rp+f3").unwrap();
    assert_eq!(s.voice(), "en-gb-x-rp+f3");
    let gb = s.synthesize(text).unwrap();
    assert!(!gb.samples.is_empty());
    assert!(
        !close(gb.samples.len(), us.samples.len()),
        "voices sound alike"
    );
    // A synthesizer's own voice comes back after another one was used.
    let again = synth("en-us", 160).synthesize(text).unwrap();
    assert!(close(again.samples.len(), us.samples.len()));
}

/// Zero crossings per second: rises with the voice's pitch.
fn crossings_per_s(pcm: &waymark_voice::audio::Pcm) -> f64 {
    let n = pcm
        .samples
        .windows(2)
        .filter(|w| (w[0] < 0) != (w[1] < 0))
        .count();
    n as f64 / pcm.duration_s()
}

#[test]
fn pitch_is_applied_per_synthesizer() {
    let text = PROMPTS[2];
    let with_pitch = |pitch| {
        EspeakSynthesizer::new(&VoiceSettings {
            pitch: Some(pitch),
            ..VoiceSettings::default()
        })
        .unwrap()
    };
    let mut low = with_pitch(5);
    let mut high = with_pitch(95);
    let l = crossings_per_s(&low.synthesize(text).unwrap());
    let h = crossings_per_s(&high.synthesize(text).unwrap());
    let l2 = crossings_per_s(&low.synthesize(text).unwrap());
    println!("zero crossings/s: low {l:.0} {l2:.0}, high {h:.0}");
    assert!(h > l && h > l2, "low {l} {l2}, high {h}");
}

#[test]
fn unknown_voice_is_an_init_error_naming_it() {
    let cfg = VoiceSettings {
        voice: "xx-nonexistent".to_owned(),
        ..VoiceSettings::default()
    };
    match EspeakSynthesizer::new(&cfg) {
        Err(e @ SpeakError::Init { .. }) => {
            assert!(e.to_string().contains("xx-nonexistent"), "{e}")
        }
        other => panic!("expected Init error, got {other:?}"),
    }
    let mut s = synth("en-us", 160);
    assert!(s.set_voice("xx-nonexistent").is_err());
    assert_eq!(s.voice(), "en-us");
    assert!(s.synthesize("Stop.").is_ok());
}

#[test]
fn two_threads_with_different_voices_get_their_own_audio() {
    let text = PROMPTS[2];
    let expect_us = synth("en-us", 160).synthesize(text).unwrap().samples.len();
    let expect_gb = synth("en-gb-x-rp", 200)
        .synthesize(text)
        .unwrap()
        .samples
        .len();
    assert!(!close(expect_us, expect_gb));
    let run = |voice: &'static str, rate: u32| {
        std::thread::Builder::new()
            .name(format!("espeak-{voice}"))
            .spawn(move || {
                let mut s = synth(voice, rate);
                (0..8)
                    .map(|_| s.synthesize(text).unwrap().samples.len())
                    .collect::<Vec<_>>()
            })
            .unwrap()
    };
    let a = run("en-us", 160);
    let b = run("en-gb-x-rp", 200);
    for n in a.join().unwrap() {
        assert!(
            close(n, expect_us),
            "en-us: {n} samples, expected {expect_us}"
        );
    }
    for n in b.join().unwrap() {
        assert!(
            close(n, expect_gb),
            "en-gb: {n} samples, expected {expect_gb}"
        );
    }
}

#[test]
fn wav_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("prompt.wav");
    let pcm = synth("en-us", 160).synthesize(PROMPTS[1]).unwrap();
    wav::write(&path, &pcm).unwrap();
    let back = wav::read(&path).unwrap();
    assert_eq!(back.sample_rate, pcm.sample_rate);
    assert_eq!(back.samples, pcm.samples);
    let at16k = pcm.to_16k().unwrap();
    assert_eq!(at16k.sample_rate, 16_000);
    assert!((at16k.duration_s() - pcm.duration_s()).abs() < 0.05);
}

#[test]
fn configs_open_their_backends() {
    let mut s = SpeakerConfig::default()
        .synthesizer()
        .unwrap()
        .open()
        .unwrap();
    assert_eq!(s.name(), "espeak");
    assert!(!s.synthesize("Stop.").unwrap().samples.is_empty());
    let text = SpeakerConfig::Text(TextSpeakerConfig::default());
    assert!(matches!(
        text.synthesizer(),
        Err(SpeakError::InvalidConfig { .. })
    ));
    assert_eq!(text.open(&AudioOutput::default()).unwrap().name(), "text");
}

#[test]
fn espeak_synthesizer_conformance() {
    let mut s = SynthesizerConfig::default().open().unwrap();
    synthesizer_conformance(s.as_mut());
}
