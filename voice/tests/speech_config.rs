//! The `[voice.speaker]` config section and the backends a default build opens.

use std::time::Duration;

use waymark_voice::speech::conformance::speaker_conformance;
use waymark_voice::speech::{
    AudioOutput, SpeakError, Speaker, SpeakerConfig, SynthesizerConfig, TextSpeakerConfig,
    VoiceSettings,
};

#[test]
fn config_defaults_and_toml() {
    let c: SpeakerConfig = toml::from_str("backend = \"auto\"").unwrap();
    assert_eq!(c, SpeakerConfig::default());
    assert_eq!(c.voice(), VoiceSettings::default());
    assert_eq!(c.voice().voice, "en-us");
    assert_eq!(c.voice().rate_wpm, 160);
    assert_eq!(c.voice().pitch, None);
    let c: SpeakerConfig =
        toml::from_str("backend = \"tts\"\nrate_wpm = 1000\npitch = 70").unwrap();
    assert_eq!(c.backend(), "tts");
    assert_eq!(c.voice().clamped_rate_wpm(), 450);
    assert_eq!(c.voice().clamped_pitch(), Some(70));
    let err = toml::from_str::<SpeakerConfig>("backend = \"festival\"").unwrap_err();
    assert!(
        err.to_string().contains("unknown variant `festival`"),
        "{err}"
    );
    let err = toml::from_str::<SpeakerConfig>("backend = \"espeak\"\nrate = 200").unwrap_err();
    assert!(
        err.to_string()
            .contains("unknown field `rate`, expected one of `voice`, `rate_wpm`, `pitch`"),
        "{err}"
    );
    let err = toml::from_str::<SpeakerConfig>("backend = \"text\"\nvoice = \"en-us\"").unwrap_err();
    assert!(err.to_string().contains("unknown field `voice`"), "{err}");
    for c in [
        SpeakerConfig::default(),
        SpeakerConfig::Text(TextSpeakerConfig::default()),
    ] {
        let written = toml::to_string(&c).unwrap();
        assert_eq!(toml::from_str::<SpeakerConfig>(&written).unwrap(), c);
    }
}

#[test]
fn text_speaker_conformance_through_the_config() {
    let cfg = SpeakerConfig::Text(TextSpeakerConfig { rate_wpm: 400 });
    let mut s: Box<dyn Speaker> = cfg.open(&AudioOutput::default()).unwrap();
    assert_eq!(s.name(), "text");
    speaker_conformance(
        s.as_mut(),
        &mut |d| std::thread::sleep(d),
        Duration::from_millis(10),
        Duration::from_secs(10),
    );
}

#[cfg(not(feature = "espeak"))]
#[test]
fn espeak_not_built_is_a_clear_error() {
    match SpeakerConfig::default().synthesizer().unwrap().open() {
        Err(e @ SpeakError::NotInBuild(_)) => {
            assert_eq!(
                e.to_string(),
                "the espeak synthesizer is not in this build; rebuild waymark with `--features espeak`"
            )
        }
        Err(e) => panic!("wrong error {e}"),
        Ok(_) => panic!("espeak opened without the feature"),
    }
}

#[cfg(not(all(feature = "espeak", feature = "cpal")))]
#[test]
fn espeak_speaker_names_the_missing_features() {
    let cfg = SpeakerConfig::Espeak(VoiceSettings::default());
    let err = cfg.open(&AudioOutput::default()).err().expect("opened");
    assert!(matches!(err, SpeakError::NotInBuild(_)), "{err}");
    assert!(
        err.to_string()
            .contains("rebuild waymark with `--features "),
        "{err}"
    );
}

#[cfg(not(feature = "tts"))]
#[test]
fn tts_not_built_is_a_clear_error() {
    let cfg = SpeakerConfig::Tts(VoiceSettings::default());
    let err = cfg.open(&AudioOutput::default()).err().expect("opened");
    assert_eq!(
        err.to_string(),
        "the tts speaker is not in this build; rebuild waymark with `--features tts`"
    );
    // `auto` falls back to text when nothing better is built.
    if !cfg!(all(feature = "espeak", feature = "cpal")) {
        assert_eq!(
            SpeakerConfig::default()
                .open(&AudioOutput::default())
                .unwrap()
                .name(),
            "text"
        );
    }
}

#[test]
fn synthesizer_for_a_speaker_only_backend_is_refused() {
    for cfg in [
        SpeakerConfig::Tts(VoiceSettings::default()),
        SpeakerConfig::Text(TextSpeakerConfig::default()),
    ] {
        assert!(matches!(
            cfg.synthesizer(),
            Err(SpeakError::InvalidConfig { .. })
        ));
    }
    assert_eq!(
        SpeakerConfig::default().synthesizer().unwrap(),
        SynthesizerConfig::Espeak(VoiceSettings::default())
    );
}
