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
