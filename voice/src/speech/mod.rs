//! Speech out: synthesizers (text → [`Pcm`]) and speakers (text → sound in the room).
//!
//! A [`Synthesizer`] renders a prompt into samples (espeak-ng); the scripted mode writes
//! them to WAV files and the live mode plays them through an audio device. A [`Speaker`]
//! says a prompt now and can be cut off (barge-in); the `tts` backend (speech-dispatcher)
//! is a speaker only, because it has no synthesis to a buffer.

use crate::audio::Pcm;

/// What can go wrong when speaking.
#[derive(Debug, thiserror::Error)]
pub enum SpeakError {
    /// The voice, engine or daemon could not be started.
    #[error("speech output: {0}")]
    Init(String),
    /// Synthesis or playback of one prompt failed.
    #[error("speaking failed: {0}")]
    Speak(String),
    /// The backend was not compiled in.
    #[error("the {backend} speaker is not built in; rebuild with `--features {feature}`")]
    NotBuilt {
        /// The backend asked for.
        backend: &'static str,
        /// The cargo feature that provides it.
        feature: &'static str,
    },
}

/// Text to samples.
pub trait Synthesizer: Send {
    /// The backend's name, for logs.
    fn name(&self) -> &str;
    /// Renders `text` as mono 16-bit audio (at the engine's own rate).
    fn synthesize(&mut self, text: &str) -> Result<Pcm, SpeakError>;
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
}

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

/// Which speech output to open.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
#[non_exhaustive]
pub enum SpeechBackend {
    /// The best one built in and usable: for a [`Speaker`], `tts` when it is built and
    /// `SPEECHD_ADDRESS` is set, else `text`; for a [`Synthesizer`], `espeak`.
    #[default]
    Auto,
    /// libespeak-ng, synthesis to a buffer (feature `espeak`).
    Espeak,
    /// speech-dispatcher (feature `tts`); a [`Speaker`] only.
    Tts,
    /// Lines of text on stdout; a [`Speaker`] only, always built.
    Text,
}

impl SpeechBackend {
    /// The name used in config files.
    pub fn name(self) -> &'static str {
        match self {
            SpeechBackend::Auto => "auto",
            SpeechBackend::Espeak => "espeak",
            SpeechBackend::Tts => "tts",
            SpeechBackend::Text => "text",
        }
    }
}

/// The `[speech]` section of the config: which backend, which voice, how fast.
///
/// ```toml
/// [speech]
/// backend = "espeak"   # "auto" | "espeak" | "tts" | "text"
/// voice = "en-us"      # an espeak-ng voice name (`espeak-ng --voices`)
/// rate_wpm = 160       # words per minute, clamped to 80–450
/// # pitch = 50         # 0–100, the voice's own when absent
/// ```
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct SpeakerConfig {
    /// Which backend to open.
    pub backend: SpeechBackend,
    /// The voice: an espeak-ng voice name such as `en-us`, `en-gb-x-rp` or `en-us+f3`
    /// (espeak); for `tts`, a speech-dispatcher voice name or a language tag.
    pub voice: String,
    /// Speaking rate in words per minute, clamped to
    /// [`MIN_RATE_WPM`]–[`MAX_RATE_WPM`].
    pub rate_wpm: u32,
    /// Base pitch, 0–100 (espeak-ng's scale, 50 is its normal); `None` keeps the voice's.
    pub pitch: Option<u8>,
}

impl Default for SpeakerConfig {
    fn default() -> Self {
        Self {
            backend: SpeechBackend::Auto,
            voice: DEFAULT_VOICE.to_owned(),
            rate_wpm: DEFAULT_RATE_WPM,
            pitch: None,
        }
    }
}

impl SpeakerConfig {
    /// The rate clamped to [`MIN_RATE_WPM`]–[`MAX_RATE_WPM`].
    pub fn clamped_rate_wpm(&self) -> u32 {
        self.rate_wpm.clamp(MIN_RATE_WPM, MAX_RATE_WPM)
    }

    /// The pitch clamped to 0–100, if set.
    pub fn clamped_pitch(&self) -> Option<u8> {
        self.pitch.map(|p| p.min(100))
    }
}

/// Opens the [`Synthesizer`] that `cfg` names: `espeak` (or `auto`).
///
/// Errors: [`SpeakError::NotBuilt`] when the `espeak` feature is off;
/// [`SpeakError::Init`] for an unknown voice, or for `tts`/`text`, which cannot render to
/// a buffer (open those with [`open_speaker`]).
pub fn open_synthesizer(cfg: &SpeakerConfig) -> Result<Box<dyn Synthesizer>, SpeakError> {
    match cfg.backend {
        SpeechBackend::Auto | SpeechBackend::Espeak => open_espeak(cfg),
        other => Err(SpeakError::Init(format!(
            "the {} backend cannot synthesize to a buffer; use backend = \"espeak\"",
            other.name()
        ))),
    }
}

#[cfg(feature = "espeak")]
fn open_espeak(cfg: &SpeakerConfig) -> Result<Box<dyn Synthesizer>, SpeakError> {
    Ok(Box::new(espeak::EspeakSynthesizer::new(cfg)?))
}

#[cfg(not(feature = "espeak"))]
fn open_espeak(_cfg: &SpeakerConfig) -> Result<Box<dyn Synthesizer>, SpeakError> {
    Err(SpeakError::NotBuilt {
        backend: "espeak",
        feature: "espeak",
    })
}

/// Opens the [`Speaker`] that `cfg` names: `tts`, `text`, or `auto`.
///
/// `auto` is `tts` when that feature is built and `SPEECHD_ADDRESS` is set (falling back
/// to `text`, with a warning, when the daemon cannot be reached), else `text`.
/// `espeak` is a [`Synthesizer`]: play it through an audio device speaker (feature `cpal`).
///
/// Errors: [`SpeakError::NotBuilt`] for `tts` without the feature; [`SpeakError::Init`]
/// when speech-dispatcher is unreachable (the `tts` module, feature `tts`, says what it
/// needs).
pub fn open_speaker(cfg: &SpeakerConfig) -> Result<Box<dyn Speaker>, SpeakError> {
    match cfg.backend {
        SpeechBackend::Text => Ok(Box::new(TextSpeaker::stdout(cfg.clamped_rate_wpm()))),
        SpeechBackend::Tts => open_tts(cfg),
        SpeechBackend::Auto => {
            if cfg!(feature = "tts") && std::env::var_os("SPEECHD_ADDRESS").is_some() {
                match open_tts(cfg) {
                    Ok(s) => return Ok(s),
                    Err(e) => tracing::warn!("speech-dispatcher unusable, speaking as text: {e}"),
                }
            }
            Ok(Box::new(TextSpeaker::stdout(cfg.clamped_rate_wpm())))
        }
        SpeechBackend::Espeak => Err(SpeakError::Init(
            "the espeak backend is a synthesizer: open it with open_synthesizer and play it \
             through an audio device speaker"
                .to_owned(),
        )),
    }
}

#[cfg(feature = "tts")]
fn open_tts(cfg: &SpeakerConfig) -> Result<Box<dyn Speaker>, SpeakError> {
    Ok(Box::new(tts::TtsSpeaker::new(cfg)?))
}

#[cfg(not(feature = "tts"))]
fn open_tts(_cfg: &SpeakerConfig) -> Result<Box<dyn Speaker>, SpeakError> {
    Err(SpeakError::NotBuilt {
        backend: "tts",
        feature: "tts",
    })
}
