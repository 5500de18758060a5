//! The Vosk backend links, starts and reports model problems at start-up. There is no
//! English Vosk model on this machine, so recognition itself is not tested here.
#![cfg(feature = "vosk")]

use waymark_voice::asr::vosk::Vosk;
use waymark_voice::asr::{AsrError, AutoRecognizerConfig, Grammar, RecognizerConfig, VoskConfig};

fn grammar() -> Grammar {
    Grammar::for_sentences(&["yes".to_owned(), "no".to_owned()])
}

#[test]
fn a_missing_model_directory_is_a_model_error() {
    match Vosk::new(std::path::Path::new("/nonexistent/vosk-model"), &grammar()) {
        Err(AsrError::Model(m)) => assert!(m.contains("/nonexistent/vosk-model"), "{m}"),
        other => panic!("{:?}", other.err()),
    }
}

#[test]
fn an_empty_model_directory_is_a_model_error() {
    let dir = tempfile::tempdir().unwrap();
    match Vosk::new(dir.path(), &grammar()) {
        Err(AsrError::Model(m)) => assert!(m.contains(&dir.path().display().to_string()), "{m}"),
        other => panic!("{:?}", other.err()),
    }
}

#[test]
fn open_needs_a_configured_model() {
    let cfg = RecognizerConfig::Vosk(VoskConfig {
        model_dir: "/nonexistent/vosk-model".into(),
        min_confidence: 0.0,
    });
    assert!(matches!(cfg.open(&grammar()), Err(AsrError::Model(_))));
    // "auto" without Vosk settings falls back to PocketSphinx when it is built.
    let cfg = RecognizerConfig::Auto(AutoRecognizerConfig::default());
    let auto = cfg.open(&grammar());
    if cfg!(feature = "pocketsphinx") {
        assert_eq!(auto.unwrap().name(), "pocketsphinx");
    } else {
        assert!(matches!(auto, Err(AsrError::NotInBuild(_))));
    }
}

/// The recognizer suite on Vosk: `WAYMARK_VOSK_MODEL=DIR cargo test -p waymark-voice
/// --features vosk -- --ignored vosk_conformance` with an English model (there is none
/// on this machine).
#[test]
#[ignore = "needs an English Vosk model in WAYMARK_VOSK_MODEL"]
fn vosk_conformance() {
    use waymark_voice::asr::conformance::{Utterance, recognizer_conformance};
    use waymark_voice::audio::wav;
    let dir = std::env::var("WAYMARK_VOSK_MODEL").unwrap_or_else(|_| "vosk-model".into());
    let cfg = RecognizerConfig::Vosk(VoskConfig {
        model_dir: dir.into(),
        min_confidence: 0.0,
    });
    let mut r = cfg.open(&grammar()).unwrap();
    let fixtures = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/wav");
    let yes = wav::read_16k(&fixtures.join("en-us-190-yes-clean.wav"))
        .unwrap()
        .samples;
    let silence = vec![0i16; 16_000];
    recognizer_conformance(
        r.as_mut(),
        &[
            Utterance {
                pcm: &yes,
                expected: Some("yes"),
            },
            Utterance {
                pcm: &silence,
                expected: None,
            },
        ],
    );
}
