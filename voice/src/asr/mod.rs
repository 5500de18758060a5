//! Speech in: recognizers that turn one utterance of 16 kHz mono audio into [`Heard`].
//!
//! The live stream is cut into utterances by `crate::vad::Endpointer` (when it
//! lands); each utterance is fed to a [`Recognizer`] (streaming: [`Recognizer::begin`], [`Recognizer::feed`] as
//! audio arrives, [`Recognizer::end`] after the endpoint, so decoding overlaps speech).
//! Recognition is restricted to a grammar of what the dialog understands; speech outside
//! it is *rejected* (`confidence` 0) rather than forced onto a command.
//!
//! | module | backend | feature |
//! |---|---|---|
//! | [`grammar`] | [`Grammar`]: the dialog's sentences as JSGF and as a phrase list | always |
//! | [`lexicon`] | [`lexicon::Lexicon`]: a CMU pronunciation dictionary; the destination words it lacks | always |
//! | `pocketsphinx` | `PocketSphinx`: Debian's libpocketsphinx 0.8, grammar + phone-loop rejection | `pocketsphinx` |
//! | `vosk` | `Vosk`: libvosk with a phrase-list grammar | `vosk` |
//! | [`text`] | [`text::TextRecognizer`]: typed lines, for development | always |
//!
//! [`open`] picks the backend named by a [`RecognizerConfig`] (a TOML section):
//!
//! ```toml
//! backend = "auto"          # "auto" | "pocketsphinx" | "vosk" | "text"
//! min_confidence = 0.0      # below: rejected (0: the backend's own rejection only)
//! # vosk_model_dir = "/opt/vosk-model-en"
//! ```

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

pub mod grammar;
pub mod lexicon;
#[cfg(feature = "pocketsphinx")]
pub mod pocketsphinx;
pub mod text;
#[cfg(feature = "vosk")]
pub mod vosk;

pub use grammar::{Grammar, Sentence};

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

/// Which recognizer [`open`] makes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    /// Vosk when it is built and `vosk_model_dir` is set, else PocketSphinx when it is
    /// built, else [`AsrError::NotBuilt`].
    #[default]
    Auto,
    /// PocketSphinx (feature `pocketsphinx`).
    Pocketsphinx,
    /// Vosk (feature `vosk`).
    Vosk,
    /// Typed lines on standard input ([`text::TextRecognizer`]).
    Text,
}

/// Debian's `pocketsphinx-en-us` model directory.
pub const DEBIAN_MODEL_DIR: &str = "/usr/share/pocketsphinx/model/en-us";

/// How to make a recognizer: the `[asr]` section of the config. Every field has a
/// default (Debian's model paths), so an empty section works.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RecognizerConfig {
    /// The backend.
    pub backend: Backend,
    /// PocketSphinx acoustic model directory (`-hmm`).
    pub hmm_dir: PathBuf,
    /// PocketSphinx pronunciation dictionary (`-dict`).
    pub dict_path: PathBuf,
    /// PocketSphinx phone language model of the rejection pass (`-allphone`).
    pub phone_lm_path: PathBuf,
    /// PocketSphinx rejection: the acoustic log-likelihood ratio of the grammar path
    /// against a free phone loop, per 10 ms frame (score units; 0 means the grammar
    /// explains the audio as well as free phones). This threshold is for the sentences
    /// that act at once: answers (yes, no, "the first one") and cancel/stop; below it
    /// they are rejected. `None`: no phone-loop pass (a grammar result is always
    /// accepted). Tuned on `tests/fixtures/wav`.
    pub reject_below_per_frame: Option<f64>,
    /// The threshold for questions the wearer asks (where am I, repeat, help, how far,
    /// what is next): a false accept only makes waymark say something.
    pub reject_questions_below_per_frame: f64,
    /// The threshold for requests to go somewhere: a false accept only makes waymark ask
    /// "Shall I take you there?", which needs a "yes" at the strict threshold.
    pub reject_requests_below_per_frame: f64,
    /// Vosk model directory; `None`: Vosk is not used by `auto`.
    pub vosk_model_dir: Option<PathBuf>,
    /// Any backend: results with a lower confidence are reported as rejected
    /// (confidence 0). Default 0: only the backend's own rejection (for PocketSphinx,
    /// `reject_below_per_frame`, which maps onto confidence 0 … 1 above it).
    pub min_confidence: f32,
}

impl Default for RecognizerConfig {
    fn default() -> Self {
        Self {
            backend: Backend::Auto,
            hmm_dir: PathBuf::from(DEBIAN_MODEL_DIR).join("en-us"),
            dict_path: PathBuf::from(DEBIAN_MODEL_DIR).join("cmudict-en-us.dict"),
            phone_lm_path: PathBuf::from(DEBIAN_MODEL_DIR).join("en-us-phone.lm.bin"),
            reject_below_per_frame: Some(DEFAULT_REJECT_BELOW_PER_FRAME),
            reject_questions_below_per_frame: -22.0,
            reject_requests_below_per_frame: -23.5,
            vosk_model_dir: None,
            min_confidence: 0.0,
        }
    }
}

/// The default of [`RecognizerConfig::reject_below_per_frame`].
pub const DEFAULT_REJECT_BELOW_PER_FRAME: f64 = -16.5;

/// Makes the recognizer `cfg` names, restricted to `grammar`. Model problems are found
/// here, at start-up ([`AsrError::Model`], [`AsrError::Grammar`]); a backend that is not
/// compiled in is [`AsrError::NotBuilt`].
pub fn open(cfg: &RecognizerConfig, grammar: &Grammar) -> Result<Box<dyn Recognizer>, AsrError> {
    let backend = match cfg.backend {
        Backend::Auto if cfg!(feature = "vosk") && cfg.vosk_model_dir.is_some() => Backend::Vosk,
        Backend::Auto if cfg!(feature = "pocketsphinx") => Backend::Pocketsphinx,
        Backend::Auto => {
            return Err(AsrError::NotBuilt {
                backend: "auto (pocketsphinx or vosk)",
                feature: "pocketsphinx",
            });
        }
        b => b,
    };
    tracing::info!(?backend, "opening the recognizer");
    let inner: Box<dyn Recognizer> = match backend {
        Backend::Text => Box::new(text::TextRecognizer::stdin()),
        Backend::Pocketsphinx => open_pocketsphinx(cfg, grammar)?,
        Backend::Vosk | Backend::Auto => open_vosk(cfg, grammar)?,
    };
    Ok(Box::new(MinConfidence {
        inner,
        min: cfg.min_confidence,
    }))
}

#[cfg(feature = "pocketsphinx")]
fn open_pocketsphinx(
    cfg: &RecognizerConfig,
    grammar: &Grammar,
) -> Result<Box<dyn Recognizer>, AsrError> {
    Ok(Box::new(pocketsphinx::PocketSphinx::new(cfg, grammar)?))
}

#[cfg(not(feature = "pocketsphinx"))]
fn open_pocketsphinx(_: &RecognizerConfig, _: &Grammar) -> Result<Box<dyn Recognizer>, AsrError> {
    Err(AsrError::NotBuilt {
        backend: "pocketsphinx",
        feature: "pocketsphinx",
    })
}

#[cfg(feature = "vosk")]
fn open_vosk(cfg: &RecognizerConfig, grammar: &Grammar) -> Result<Box<dyn Recognizer>, AsrError> {
    let dir = cfg.vosk_model_dir.as_deref().ok_or_else(|| {
        AsrError::Model("no Vosk model configured (set `vosk_model_dir`)".to_owned())
    })?;
    Ok(Box::new(vosk::Vosk::new(dir, grammar)?))
}

#[cfg(not(feature = "vosk"))]
fn open_vosk(_: &RecognizerConfig, _: &Grammar) -> Result<Box<dyn Recognizer>, AsrError> {
    Err(AsrError::NotBuilt {
        backend: "vosk",
        feature: "vosk",
    })
}

/// Rejects results below a confidence.
struct MinConfidence {
    inner: Box<dyn Recognizer>,
    min: f32,
}

impl Recognizer for MinConfidence {
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn begin(&mut self) -> Result<(), AsrError> {
        self.inner.begin()
    }
    fn feed(&mut self, pcm: &[i16]) -> Result<(), AsrError> {
        self.inner.feed(pcm)
    }
    fn end(&mut self) -> Result<Heard, AsrError> {
        let mut heard = self.inner.end()?;
        if heard.confidence < self.min {
            heard.confidence = 0.0;
        }
        Ok(heard)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_from_toml_with_defaults() {
        let cfg: RecognizerConfig =
            toml::from_str("backend = \"text\"\nmin_confidence = 0.5").unwrap();
        assert_eq!(cfg.backend, Backend::Text);
        assert_eq!(cfg.min_confidence, 0.5);
        assert_eq!(cfg.hmm_dir, RecognizerConfig::default().hmm_dir);
        let empty: RecognizerConfig = toml::from_str("").unwrap();
        assert_eq!(empty, RecognizerConfig::default());
        let text = toml::to_string(&RecognizerConfig::default()).unwrap();
        assert_eq!(
            toml::from_str::<RecognizerConfig>(&text).unwrap(),
            RecognizerConfig::default()
        );
    }

    #[test]
    fn backends_that_are_not_built_say_so() {
        let g = Grammar::for_sentences(&["yes".to_owned()]);
        let mut cfg = RecognizerConfig {
            backend: Backend::Vosk,
            ..Default::default()
        };
        if !cfg!(feature = "vosk") {
            assert!(matches!(
                open(&cfg, &g),
                Err(AsrError::NotBuilt {
                    feature: "vosk",
                    ..
                })
            ));
        }
        cfg.backend = Backend::Pocketsphinx;
        if !cfg!(feature = "pocketsphinx") {
            assert!(matches!(
                open(&cfg, &g),
                Err(AsrError::NotBuilt {
                    feature: "pocketsphinx",
                    ..
                })
            ));
        }
        cfg.backend = Backend::Auto;
        if !cfg!(feature = "pocketsphinx") && !cfg!(feature = "vosk") {
            let err = open(&cfg, &g)
                .err()
                .map(|e| e.to_string())
                .unwrap_or_default();
            assert!(err.contains("--features pocketsphinx"), "{err}");
        }
    }
}
