//! The Vosk backend links, starts and reports model problems at start-up. There is no
//! English Vosk model on this machine, so recognition itself is not tested here.
#![cfg(feature = "vosk")]

use waymark_voice::asr::vosk::Vosk;
use waymark_voice::asr::{AsrError, Backend, Grammar, RecognizerConfig, open};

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
    let cfg = RecognizerConfig {
        backend: Backend::Vosk,
        ..Default::default()
    };
    assert!(matches!(open(&cfg, &grammar()), Err(AsrError::Model(_))));
    // "auto" without a Vosk model falls back to PocketSphinx when it is built.
    let cfg = RecognizerConfig::default();
    let auto = open(&cfg, &grammar());
    if cfg!(feature = "pocketsphinx") {
        assert_eq!(auto.unwrap().name(), "pocketsphinx");
    } else {
        assert!(matches!(auto, Err(AsrError::NotBuilt { .. })));
    }
}
