//! Speech out: synthesizers (text → [`Pcm`]) and speakers (text → sound in the room).
//!
//! A [`Synthesizer`] renders a prompt into samples (espeak-ng); the scripted mode writes
//! them to WAV files and the live mode plays them through an audio device. A [`Speaker`]
//! says a prompt now and can be cut off (barge-in); the `tts` backend (speech-dispatcher)
//! is a speaker only, because it has no synthesis to a buffer.
//!
//! | kind | config | backends |
//! |---|---|---|
//! | [`Synthesizer`] | [`SynthesizerConfig`] | `espeak` (feature `espeak`) |
//! | [`Speaker`] | [`SpeakerConfig`] | `auto`, `espeak` played on the audio output (features `espeak`, `cpal`), `tts` (feature `tts`), `text` (always) |
//!
//! `conformance` (feature `testing`) holds the suites every backend passes.

use serde::{Deserialize, Serialize};

use crate::NotInBuild;
use crate::audio::Pcm;

/// A foreign error kept as the source of ours.
pub type SourceError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// What can go wrong when speaking.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SpeakError {
    /// The backend is not in this build. Retrying does not help: rebuild with the
    /// feature it names, or choose another backend.
    #[error(transparent)]
    NotInBuild(#[from] NotInBuild),
    /// The configuration cannot work (a speaker-only backend asked to render samples).
    /// Retrying does not help: choose another backend.
    #[error("invalid speech output configuration: {reason}")]
    InvalidConfig {
        /// What is wrong.
        reason: String,
    },
    /// The voice, engine, device or daemon could not be started (an unknown voice, no
    /// speech-dispatcher, no audio device), or broke down for good. The message says
    /// what to fix; retrying helps once it is fixed.
    #[error("cannot start the {backend} speech output: {reason}")]
    Init {
        /// The backend's name.
        backend: &'static str,
        /// What went wrong and what to do.
        reason: String,
        /// The library's error, when it raised one.
        #[source]
        source: Option<SourceError>,
    },
    /// Synthesis or playback of one prompt failed. The next prompt may well succeed.
    #[error("the {backend} speech output failed: {reason}")]
    Speak {
        /// The backend's name.
        backend: &'static str,
        /// What went wrong.
        reason: String,
        /// The library's error, when it raised one.
        #[source]
        source: Option<SourceError>,
    },
}

impl SpeakError {
    /// [`SpeakError::Init`] without a source.
    pub fn init(backend: &'static str, reason: impl Into<String>) -> Self {
        Self::Init {
            backend,
            reason: reason.into(),
            source: None,
        }
    }

    /// [`SpeakError::Speak`] without a source.
    pub fn speak(backend: &'static str, reason: impl Into<String>) -> Self {
        Self::Speak {
            backend,
            reason: reason.into(),
            source: None,
        }
    }
}

/// Text to samples.
pub trait Synthesizer: Send {
    /// The backend's name, for logs.
    fn name(&self) -> &str;
    /// Renders `text` as mono 16-bit audio (at the engine's own rate).
    fn synthesize(&mut self, text: &str) -> Result<Pcm, SpeakError>;
    /// Speaks the next prompts faster or slower, louder or quieter than configured
    /// (the wearer asked: "speak faster"). Engines that cannot ignore it.
    fn adjust(&mut self, _voice: VoiceAdjust) {}
}

/// The wearer's changes to the voice: factors on the configured rate and volume.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VoiceAdjust {
    /// Speaking rate, times the configured rate.
    pub rate: f32,
    /// Volume, times the configured volume.
    pub volume: f32,
}

impl Default for VoiceAdjust {
    fn default() -> Self {
        Self {
            rate: 1.0,
            volume: 1.0,
        }
    }
}

/// Text to sound in the room, now.
pub trait Speaker: Send {
    /// The backend's name, for logs.
    fn name(&self) -> &str;
    /// Starts saying `text`; returns at once (what was playing is cut off first).
    fn speak(&mut self, text: &str) -> Result<(), SpeakError>;
    /// True while the last prompt is still being said.
    fn is_speaking(&mut self) -> bool;
    /// Cuts off what is being said (barge-in, or a safety prompt).
    fn stop(&mut self) -> Result<(), SpeakError>;
    /// Speaks the next prompts faster or slower, louder or quieter than configured.
    /// Speakers that cannot ignore it.
    fn adjust(&mut self, _voice: VoiceAdjust) {}
    /// Fails once the speaker's device is lost (a headset unplugged mid-prompt), so that
    /// the caller can reopen it without waiting for the next prompt to fail. The default:
    /// a speaker that only fails when asked to speak.
    fn check(&mut self) -> Result<(), SpeakError> {
        Ok(())
    }
}

pub mod conformance;
#[cfg(feature = "espeak")]
pub mod espeak;
pub mod queue;
pub mod text;
#[cfg(feature = "tts")]
pub mod tts;

pub use queue::{DropReason, Dropped, Playback, PromptQueue, QueueConfig, Queued};
pub use text::TextSpeaker;

/// The default voice: espeak-ng's American English.
pub const DEFAULT_VOICE: &str = "en-us";
/// The default speaking rate, words per minute.
pub const DEFAULT_RATE_WPM: u32 = 160;
/// The slowest rate accepted, words per minute (espeak-ng's own limit).
pub const MIN_RATE_WPM: u32 = 80;
/// The fastest rate accepted, words per minute (espeak-ng's own limit).
pub const MAX_RATE_WPM: u32 = 450;

/// Which voice, how fast, how high: the settings of every backend that has a voice.
///
/// ```toml
/// voice = "en-us"      # an espeak-ng voice name (`espeak-ng --voices`)
/// rate_wpm = 160       # words per minute, clamped to 80–450
/// # pitch = 50         # 0–100, the voice's own when absent
/// ```
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VoiceSettings {
    /// The voice: an espeak-ng voice name such as `en-us`, `en-gb-x-rp` or `en-us+f3`
    /// (espeak); for `tts`, a speech-dispatcher voice name or a language tag.
    pub voice: String,
    /// Speaking rate in words per minute, clamped to
    /// [`MIN_RATE_WPM`]–[`MAX_RATE_WPM`].
    pub rate_wpm: u32,
    /// Base pitch, 0–100 (espeak-ng's scale, 50 is its normal); `None` keeps the voice's.
    pub pitch: Option<u8>,
}

impl Default for VoiceSettings {
    fn default() -> Self {
        Self {
            voice: DEFAULT_VOICE.to_owned(),
            rate_wpm: DEFAULT_RATE_WPM,
            pitch: None,
        }
    }
}

impl VoiceSettings {
    /// The rate clamped to [`MIN_RATE_WPM`]–[`MAX_RATE_WPM`].
    pub fn clamped_rate_wpm(&self) -> u32 {
        self.rate_wpm.clamp(MIN_RATE_WPM, MAX_RATE_WPM)
    }

    /// The pitch clamped to 0–100, if set.
    pub fn clamped_pitch(&self) -> Option<u8> {
        self.pitch.map(|p| p.min(100))
    }
}

/// Settings of the text speaker: lines on stdout, "speaking" for as long as the line
/// would take at `rate_wpm`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TextSpeakerConfig {
    /// The rate the speaking time is estimated at, words per minute (default 160).
    pub rate_wpm: u32,
}

impl Default for TextSpeakerConfig {
    fn default() -> Self {
        Self {
            rate_wpm: DEFAULT_RATE_WPM,
        }
    }
}

/// Picks and configures a synthesizer (text → samples): `backend = "espeak"`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "backend", rename_all = "snake_case", deny_unknown_fields)]
pub enum SynthesizerConfig {
    /// libespeak-ng, synthesis to a buffer (feature `espeak`).
    Espeak(VoiceSettings),
}

impl Default for SynthesizerConfig {
    fn default() -> Self {
        Self::Espeak(VoiceSettings::default())
    }
}

impl SynthesizerConfig {
    /// The backend's name in the config.
    pub fn backend(&self) -> &'static str {
        match self {
            Self::Espeak(_) => "espeak",
        }
    }

    /// Opens the synthesizer. Errors: [`SpeakError::NotInBuild`] when the `espeak`
    /// feature is off; [`SpeakError::Init`] for an unknown voice.
    pub fn open(&self) -> Result<Box<dyn Synthesizer>, SpeakError> {
        match self {
            Self::Espeak(voice) => open_espeak(voice),
        }
    }
}

#[cfg(feature = "espeak")]
fn open_espeak(voice: &VoiceSettings) -> Result<Box<dyn Synthesizer>, SpeakError> {
    Ok(Box::new(espeak::EspeakSynthesizer::new(voice)?))
}

#[cfg(not(feature = "espeak"))]
fn open_espeak(_: &VoiceSettings) -> Result<Box<dyn Synthesizer>, SpeakError> {
    Err(NotInBuild {
        kind: "synthesizer",
        backend: "espeak",
        feature: Some("espeak"),
    }
    .into())
}

/// Where a speaker that plays samples (`espeak`) plays them: the `[voice.audio]` output.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct AudioOutput {
    /// The output device (a cpal id or an ALSA name); `None`: the system default.
    pub device: Option<String>,
    /// Pace an unclocked device (files, `alsa:null`) to real time in software.
    pub paced: bool,
}

/// Picks and configures a speaker (text → sound, now): `[voice.speaker] backend = "…"`.
///
/// ```toml
/// [voice.speaker]
/// backend = "espeak"   # "auto" | "espeak" | "tts" | "text"
/// voice = "en-us"      # not for "text"
/// rate_wpm = 160
/// # pitch = 50         # not for "text"
/// ```
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "backend", rename_all = "snake_case", deny_unknown_fields)]
pub enum SpeakerConfig {
    /// The best one built: `espeak` when this build has espeak-ng and an audio output
    /// (features `espeak` and `cpal`); else `tts` when it has speech-dispatcher (feature
    /// `tts`) and `SPEECHD_ADDRESS` is set — falling back to `text`, with a warning, when
    /// the daemon cannot be reached; else `text`. For a synthesizer (samples to files,
    /// [`SpeakerConfig::synthesizer`]) it is `espeak`. The default.
    Auto(VoiceSettings),
    /// espeak-ng's samples played on the audio output (features `espeak` and `cpal`);
    /// as a synthesizer, espeak-ng alone (feature `espeak`).
    Espeak(VoiceSettings),
    /// speech-dispatcher (feature `tts`); a speaker only.
    Tts(VoiceSettings),
    /// Lines of text on stdout; a speaker only, always built.
    Text(TextSpeakerConfig),
}

impl Default for SpeakerConfig {
    fn default() -> Self {
        Self::Auto(VoiceSettings::default())
    }
}

impl SpeakerConfig {
    /// The speaking rate, words per minute (what a text output times its prompts by).
    pub fn rate_wpm(&self) -> u32 {
        match self {
            Self::Auto(v) | Self::Espeak(v) | Self::Tts(v) => v.rate_wpm,
            Self::Text(t) => t.rate_wpm,
        }
    }

    /// The backend's name in the config.
    pub fn backend(&self) -> &'static str {
        match self {
            Self::Auto(_) => "auto",
            Self::Espeak(_) => "espeak",
            Self::Tts(_) => "tts",
            Self::Text(_) => "text",
        }
    }

    /// The voice settings (a `text` speaker has only a rate).
    pub fn voice(&self) -> VoiceSettings {
        match self {
            Self::Auto(v) | Self::Espeak(v) | Self::Tts(v) => v.clone(),
            Self::Text(t) => VoiceSettings {
                rate_wpm: t.rate_wpm,
                ..VoiceSettings::default()
            },
        }
    }

    /// The synthesizer this speech output renders with, for samples written to files:
    /// espeak-ng for `auto` and `espeak`. `tts` and `text` cannot render samples
    /// ([`SpeakError::InvalidConfig`]).
    pub fn synthesizer(&self) -> Result<SynthesizerConfig, SpeakError> {
        match self {
            Self::Auto(v) | Self::Espeak(v) => Ok(SynthesizerConfig::Espeak(v.clone())),
            Self::Tts(_) | Self::Text(_) => Err(SpeakError::InvalidConfig {
                reason: format!(
                    "the {} backend cannot synthesize to a buffer; use backend = \"espeak\"",
                    self.backend()
                ),
            }),
        }
    }

    /// Opens the speaker; `espeak` (and `auto` when it picks it) plays on `output`.
    ///
    /// Errors: [`SpeakError::NotInBuild`] for a backend whose features are off;
    /// [`SpeakError::Init`] when speech-dispatcher is unreachable (`tts`), the voice is
    /// unknown or the audio output cannot be opened (`espeak`).
    pub fn open(&self, output: &AudioOutput) -> Result<Box<dyn Speaker>, SpeakError> {
        match self {
            Self::Text(t) => Ok(Box::new(TextSpeaker::stdout(
                t.rate_wpm.clamp(MIN_RATE_WPM, MAX_RATE_WPM),
            ))),
            Self::Tts(v) => open_tts(v),
            Self::Espeak(v) => open_played(v, output),
            Self::Auto(v) => {
                if cfg!(all(feature = "espeak", feature = "cpal")) {
                    return open_played(v, output);
                }
                if cfg!(feature = "tts") && std::env::var_os("SPEECHD_ADDRESS").is_some() {
                    match open_tts(v) {
                        Ok(s) => return Ok(s),
                        Err(e) => {
                            tracing::warn!("speech-dispatcher unusable, speaking as text: {e}")
                        }
                    }
                }
                Ok(Box::new(TextSpeaker::stdout(v.clamped_rate_wpm())))
            }
        }
    }
}

#[cfg(feature = "tts")]
fn open_tts(voice: &VoiceSettings) -> Result<Box<dyn Speaker>, SpeakError> {
    Ok(Box::new(tts::TtsSpeaker::new(voice)?))
}

#[cfg(not(feature = "tts"))]
fn open_tts(_: &VoiceSettings) -> Result<Box<dyn Speaker>, SpeakError> {
    Err(NotInBuild {
        kind: "speaker",
        backend: "tts",
        feature: Some("tts"),
    }
    .into())
}

#[cfg(all(feature = "espeak", feature = "cpal"))]
fn open_played(
    voice: &VoiceSettings,
    output: &AudioOutput,
) -> Result<Box<dyn Speaker>, SpeakError> {
    use crate::audio::cpal::{Playback, PlaybackOptions, PlaybackSpeaker};
    let synth = open_espeak(voice)?;
    let out = Playback::open_with(
        output.device.as_deref(),
        &PlaybackOptions {
            paced: output.paced,
            ..PlaybackOptions::default()
        },
    )
    .map_err(|e| SpeakError::Init {
        backend: "espeak",
        reason: "cannot open the audio output (check `[voice.audio] output`)".to_owned(),
        source: Some(Box::new(e)),
    })?;
    Ok(Box::new(PlaybackSpeaker::new(synth, out)))
}

#[cfg(not(all(feature = "espeak", feature = "cpal")))]
fn open_played(_: &VoiceSettings, _: &AudioOutput) -> Result<Box<dyn Speaker>, SpeakError> {
    Err(NotInBuild {
        kind: "speaker",
        backend: "espeak",
        feature: Some(if cfg!(feature = "espeak") {
            "cpal"
        } else if cfg!(feature = "cpal") {
            "espeak"
        } else {
            "espeak,cpal"
        }),
    }
    .into())
}
