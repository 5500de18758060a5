//! PocketSphinx on the synthetic fixtures: accuracy per condition, rejection of speech
//! outside the grammar, model and grammar errors. Run with `--nocapture` for the table.
#![cfg(feature = "pocketsphinx")]
#![allow(clippy::unwrap_used)] // helpers outside #[test] functions

mod asr_common;

use std::collections::BTreeMap;
use std::path::PathBuf;

use asr_common::{demo_destinations, manifest};
use waymark_voice::asr::conformance::{Utterance, recognizer_conformance};
use waymark_voice::asr::pocketsphinx::PocketSphinx;
use waymark_voice::asr::{AsrError, Grammar, PocketSphinxConfig, Recognizer, RecognizerConfig};
use waymark_voice::audio::wav;
use waymark_voice::intent::{self, Intent};

fn recognizer() -> PocketSphinx {
    let grammar = Grammar::for_dialog(&demo_destinations());
    PocketSphinx::new(&PocketSphinxConfig::default(), &grammar).unwrap()
}

#[derive(Default)]
struct Row {
    in_total: u32,
    exact: u32,
    intent_ok: u32,
    false_reject: u32,
    oog_total: u32,
    false_accept: u32,
    yes_no_accept: u32,
}

#[test]
fn accuracy_and_rejection_on_the_fixtures() {
    let mut r = recognizer();
    let mut table: BTreeMap<(String, String, String), Row> = BTreeMap::new();
    let mut in_llr = Vec::new();
    let mut oog_llr = Vec::new();
    for f in manifest() {
        let pcm = wav::read_16k(&f.file).unwrap();
        let heard = r.recognize(&pcm.samples).unwrap();
        let llr = r.last_scores().llr_per_frame;
        let row = table
            .entry((f.voice.clone(), f.speed.clone(), f.noise.clone()))
            .or_default();
        let said = intent::parse(&heard.text);
        if f.in_grammar {
            in_llr.push(llr);
            row.in_total += 1;
            if heard.rejected() {
                row.false_reject += 1;
            } else {
                row.exact += u32::from(heard.text == f.text);
                row.intent_ok += u32::from(said == intent::parse(&f.text));
            }
        } else {
            oog_llr.push(llr);
            row.oog_total += 1;
            if !heard.rejected() {
                row.false_accept += 1;
                if matches!(
                    said,
                    Intent::Yes | Intent::No | Intent::Cancel | Intent::Choose { .. }
                ) {
                    row.yes_no_accept += 1;
                }
            }
        }
        println!(
            "{:<60} heard {:<36} conf {:.2} llr/frame {:7.1}",
            f.file.file_name().unwrap().to_string_lossy(),
            format!("{:?}", heard.text),
            heard.confidence,
            llr
        );
    }
    println!("\n| voice | wpm | noise | exact | intent | false reject | OOG false accept |");
    println!("|---|---|---|---|---|---|---|");
    let mut totals = Row::default();
    for ((voice, speed, noise), row) in &table {
        println!(
            "| {voice} | {speed} | {noise} | {}/{} | {}/{} | {}/{} | {}/{} |",
            row.exact,
            row.in_total,
            row.intent_ok,
            row.in_total,
            row.false_reject,
            row.in_total,
            row.false_accept,
            row.oog_total
        );
        totals.in_total += row.in_total;
        totals.exact += row.exact;
        totals.intent_ok += row.intent_ok;
        totals.false_reject += row.false_reject;
        totals.oog_total += row.oog_total;
        totals.false_accept += row.false_accept;
    }
    println!(
        "| all | | | {}/{} | {}/{} | {}/{} | {}/{} |",
        totals.exact,
        totals.in_total,
        totals.intent_ok,
        totals.in_total,
        totals.false_reject,
        totals.in_total,
        totals.false_accept,
        totals.oog_total
    );
    let range = |v: &[f64]| {
        let min = v.iter().cloned().fold(f64::INFINITY, f64::min);
        let max = v.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        (min, max)
    };
    println!(
        "llr/frame in grammar {:?}, out of grammar {:?}",
        range(&in_llr),
        range(&oog_llr)
    );

    // Bounds measured with the default thresholds (yes, no, choices, resume: worst word
    // −4; cancel and stop −23.5, pause −0.5, settings −16.5, questions −22, requests
    // −23.5 per frame, averaged over the utterance): 38/64 right, 10/40 out-of-grammar
    // accepts, all harmless. (Before the noise work, with acting judged by the average at
    // −16.5: 40/64 and 9/40; with the worst-word rule for every acting sentence: 31/64.)
    for ((voice, speed, noise), row) in &table {
        let floor = floor(voice, noise);
        assert!(
            row.intent_ok >= floor,
            "{voice} {speed} {noise}: {}/{} < {floor}",
            row.intent_ok,
            row.in_total
        );
        assert!(
            row.false_accept <= 2,
            "{voice} {speed} {noise}: {} false accepts",
            row.false_accept
        );
        assert_eq!(
            row.yes_no_accept, 0,
            "{voice} {speed} {noise}: out-of-grammar speech accepted as yes, no, a choice or cancel"
        );
    }
    assert!(
        totals.intent_ok >= 30,
        "{} in-grammar right",
        totals.intent_ok
    );
    // Every false accept is harmless (a question, or a request that the dialog confirms):
    // checked per row above (`yes_no_accept`, which counts yes, no, cancel and choices).
    assert!(
        totals.false_accept <= 10,
        "{} false accepts",
        totals.false_accept
    );
}

/// The least number of the 8 in-grammar sentences whose intent must come out right
/// (and be accepted), per voice and noise; measured, with the rejection threshold
/// costing most of the misses.
fn floor(voice: &str, noise: &str) -> u32 {
    match (voice, noise) {
        ("en-us", "clean") => 4,
        ("en-us", _) => 1,
        _ => 3,
    }
}

#[test]
fn go_forward_is_rejected() {
    let path = PathBuf::from("/usr/share/pocketsphinx/test/data/goforward.raw");
    let pcm = wav::read_raw_s16le(&path, 16_000).unwrap();
    let mut r = recognizer();
    let heard = r.recognize(&pcm.samples).unwrap();
    println!("goforward.raw: {heard:?} {:?}", r.last_scores());
    // Heard as "go to fire extinguisher" at −24.4 per frame: a doubtful request (the
    // dialog asks "Did you say fire extinguisher?"), never one acted on.
    assert!(heard.confidence < 0.5, "{heard:?}");
}

#[test]
fn streaming_matches_a_whole_utterance() {
    let mut r = recognizer();
    let f = asr_common::fixtures_dir().join("en-us-130-take-me-to-room-one-oh-four-clean.wav");
    let pcm = wav::read_16k(&f).unwrap();
    let whole = r.recognize(&pcm.samples).unwrap();
    r.begin().unwrap();
    for chunk in pcm.samples.chunks(1600) {
        r.feed(chunk).unwrap();
    }
    let streamed = r.end().unwrap();
    // Live cepstral mean normalisation depends on the chunking, so the scores may
    // differ a little; the transcript does not.
    assert_eq!(whole.text, streamed.text);
    assert_eq!(streamed.text, "take me to room one oh four");
    // An end without a begin is nothing heard; a begin during an utterance restarts.
    assert!(r.end().unwrap().rejected());
    r.begin().unwrap();
    r.feed(&pcm.samples[..8000]).unwrap();
    assert_eq!(r.recognize(&pcm.samples).unwrap().text, whole.text);
}

#[test]
fn silence_is_rejected() {
    let mut r = recognizer();
    let heard = r.recognize(&vec![0i16; 16_000]).unwrap();
    assert!(heard.rejected(), "{heard:?}");
}

#[test]
fn missing_model_files_are_named() {
    let g = Grammar::for_sentences(&["yes".to_owned()]);
    let cases = [
        PocketSphinxConfig {
            hmm_dir: "/nonexistent/hmm".into(),
            ..Default::default()
        },
        PocketSphinxConfig {
            dict_path: "/nonexistent/x.dict".into(),
            ..Default::default()
        },
        PocketSphinxConfig {
            phone_lm_path: "/nonexistent/p.lm.bin".into(),
            reject_below_per_frame: Some(-20.0),
            ..Default::default()
        },
    ];
    for (cfg, path) in cases.iter().zip([
        "/nonexistent/hmm",
        "/nonexistent/x.dict",
        "/nonexistent/p.lm.bin",
    ]) {
        match PocketSphinx::new(cfg, &g) {
            Err(AsrError::Model(m)) => assert!(m.contains(path), "{m}"),
            other => panic!("{:?}", other.err()),
        }
    }
    // A directory without the model files in it.
    let empty = tempfile::tempdir().unwrap();
    let cfg = PocketSphinxConfig {
        hmm_dir: empty.path().into(),
        ..Default::default()
    };
    assert!(matches!(PocketSphinx::new(&cfg, &g), Err(AsrError::Model(m)) if m.contains("mdef")));
}

#[test]
fn words_missing_from_the_dictionary_are_named() {
    let g = Grammar::for_sentences(&["take me to the zzyzxqv lounge".to_owned()]);
    match PocketSphinx::new(&PocketSphinxConfig::default(), &g) {
        Err(AsrError::Grammar(m)) => assert!(m.contains("zzyzxqv"), "{m}"),
        other => panic!("{:?}", other.err()),
    }
}

#[test]
fn the_dialog_grammar_loads_through_open() {
    let grammar = Grammar::for_dialog(&demo_destinations());
    for s in grammar.sentences() {
        assert_eq!(Some(intent::parse(&s.text)), s.intent, "{}", s.text);
    }
    let cfg = RecognizerConfig::Pocketsphinx(PocketSphinxConfig::default());
    let mut r = cfg.open(&grammar).unwrap();
    assert_eq!(r.name(), "pocketsphinx");
    let pcm = wav::read_16k(&asr_common::fixtures_dir().join("en-us-190-yes-clean.wav")).unwrap();
    assert_eq!(r.recognize(&pcm.samples).unwrap().text, "yes");
    fn is_send<T: Send>() {}
    is_send::<PocketSphinx>();
}

/// The recognizer suite on PocketSphinx through the config, on fixtures of each kind:
/// answers, a request, a question, out-of-grammar speech and silence.
#[test]
fn pocketsphinx_conformance() {
    let grammar = Grammar::for_dialog(&demo_destinations());
    // The trait's contract (whole or in pieces, rejection, silence), with acting words
    // judged by the average as before the noise work: the default worst-word rule for
    // "yes" refuses these fixtures' "yes" depending on the order they are heard in
    // (cepstral mean adaptation) — that rule at work, not this test's subject.
    let cfg = waymark_voice::asr::PocketSphinxConfig {
        acting_by_average: true,
        reject_below_per_frame: Some(-16.5),
        ..Default::default()
    };
    let mut r = RecognizerConfig::Pocketsphinx(cfg).open(&grammar).unwrap();
    assert_eq!(r.name(), "pocketsphinx");
    let dir = asr_common::fixtures_dir();
    let pcm = |name: &str| wav::read_16k(&dir.join(name)).unwrap().samples;
    // Clear cases: PocketSphinx adapts to the speaker from utterance to utterance, so
    // one near its threshold may be accepted in one order and rejected in another.
    let yes = pcm("en-us-190-yes-clean.wav");
    let where_am_i = pcm("en-us-130-where-am-i-clean.wav");
    let restroom = pcm("en-us-190-go-to-the-restroom-clean.wav");
    let turn = pcm("en-us-130-turn-left-slowly-clean.wav");
    let silence = vec![0i16; 16_000];
    let u = |pcm, expected| Utterance { pcm, expected };
    recognizer_conformance(
        r.as_mut(),
        &[
            u(&yes, Some("yes")),
            u(&where_am_i, Some("where am i")),
            u(&restroom, Some("go to the restroom")),
            u(&turn, None),
            u(&silence, None),
        ],
    );
}
