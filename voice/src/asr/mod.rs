//! Speech in: recognizers that turn one utterance of 16 kHz mono audio into [`Heard`].
//!
//! The live stream is cut into utterances by [`crate::vad::Endpointer`]; each utterance
//! is fed to a [`Recognizer`] (streaming: [`Recognizer::begin`], [`Recognizer::feed`] as
//! audio arrives, [`Recognizer::end`] after the endpoint, so decoding overlaps speech).
//! Recognition is restricted to a grammar of what the dialog understands; speech outside
//! it is *rejected* (`confidence` 0) rather than forced onto a command.

/// What a recognizer heard in one utterance, for [`crate::dialog::Event::Heard`].
#[derive(Clone, Debug, PartialEq)]
pub struct Heard {
    /// The transcript, lowercase words. For rejected speech, the best guess (for the
    /// log and the transcript; the dialog does not act on it).
    pub text: String,
    /// Confidence in `[0, 1]`; 0 for rejected speech.
    pub confidence: f32,
}

impl Heard {
    /// True when the recognizer rejected the utterance (out of grammar or too unsure).
    pub fn rejected(&self) -> bool {
        self.confidence <= 0.0
    }
}

/// What can go wrong with a recognizer.
#[derive(Debug, thiserror::Error)]
pub enum AsrError {
    /// The model is missing or unusable; said at start-up.
    #[error("speech model: {0}")]
    Model(String),
    /// The grammar could not be built or loaded.
    #[error("grammar: {0}")]
    Grammar(String),
    /// Decoding failed.
    #[error("recognizer: {0}")]
    Decode(String),
    /// The backend was not compiled in.
    #[error("the {backend} recognizer is not built in; rebuild with `--features {feature}`")]
    NotBuilt {
        /// The backend asked for.
        backend: &'static str,
        /// The cargo feature that provides it.
        feature: &'static str,
    },
}

/// A speech recognizer for one utterance at a time, 16 kHz mono signed 16-bit.
pub trait Recognizer: Send {
    /// The backend's name, for logs.
    fn name(&self) -> &str;
    /// Starts an utterance.
    fn begin(&mut self) -> Result<(), AsrError>;
    /// Feeds audio of the current utterance.
    fn feed(&mut self, pcm: &[i16]) -> Result<(), AsrError>;
    /// Ends the utterance and returns what was heard.
    fn end(&mut self) -> Result<Heard, AsrError>;
    /// Decodes a whole utterance.
    fn recognize(&mut self, pcm: &[i16]) -> Result<Heard, AsrError> {
        self.begin()?;
        self.feed(pcm)?;
        self.end()
    }
}
