//! The `[speech]` config section and the backends a default build opens.

use waymark_voice::speech::{
    SpeakError, Speaker, SpeakerConfig, SpeechBackend, open_speaker, open_synthesizer,
};

#[test]
fn config_defaults_and_toml() {
    let c: SpeakerConfig = toml::from_str("").unwrap();
    assert_eq!(c, SpeakerConfig::default());
    assert_eq!(c.backend, SpeechBackend::Auto);
    assert_eq!(c.voice, "en-us");
    assert_eq!(c.rate_wpm, 160);
    assert_eq!(c.pitch, None);
    let c: SpeakerConfig =
        toml::from_str("backend = \"tts\"\nrate_wpm = 1000\npitch = 70").unwrap();
    assert_eq!(c.backend, SpeechBackend::Tts);
    assert_eq!(c.clamped_rate_wpm(), 450);
    assert_eq!(c.clamped_pitch(), Some(70));
    assert!(toml::from_str::<SpeakerConfig>("backend = \"festival\"").is_err());
}

#[test]
fn text_backend_always_opens() {
    let cfg = SpeakerConfig {
        backend: SpeechBackend::Text,
        ..SpeakerConfig::default()
    };
    let mut s: Box<dyn Speaker> = open_speaker(&cfg).unwrap();
    assert_eq!(s.name(), "text");
    assert!(!s.is_speaking());
    s.stop().unwrap();
}

#[cfg(not(feature = "espeak"))]
#[test]
fn espeak_not_built_is_a_clear_error() {
    match open_synthesizer(&SpeakerConfig::default()) {
        Err(e @ SpeakError::NotBuilt { .. }) => {
            assert!(e.to_string().contains("--features espeak"), "{e}")
        }
        Err(e) => panic!("wrong error {e}"),
        Ok(_) => panic!("espeak opened without the feature"),
    }
}

#[cfg(not(feature = "tts"))]
#[test]
fn tts_not_built_is_a_clear_error() {
    let cfg = SpeakerConfig {
        backend: SpeechBackend::Tts,
        ..SpeakerConfig::default()
    };
    assert!(matches!(
        open_speaker(&cfg),
        Err(SpeakError::NotBuilt { feature: "tts", .. })
    ));
    // `auto` falls back to text.
    assert_eq!(
        open_speaker(&SpeakerConfig::default()).unwrap().name(),
        "text"
    );
}

#[test]
fn synthesizer_for_a_speaker_only_backend_is_refused() {
    let cfg = SpeakerConfig {
        backend: SpeechBackend::Tts,
        ..SpeakerConfig::default()
    };
    assert!(matches!(open_synthesizer(&cfg), Err(SpeakError::Init(_))));
}
