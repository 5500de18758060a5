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
//! [`RecognizerConfig::open`] makes the backend named by a [`RecognizerConfig`] (a TOML
//! section, tagged by `backend`; each backend has its own settings):
//!
//! ```toml
//! [voice.recognizer]
//! backend = "pocketsphinx"  # "auto" | "pocketsphinx" | "vosk" | "text"
//! min_confidence = 0.0      # below: rejected (0: the backend's own rejection only)
//! # reject_below_per_frame = -16.5
//!
//! # backend = "vosk"
//! # model_dir = "/opt/vosk-model-en"
//!
//! # backend = "auto"        # Vosk when built and [voice.recognizer.vosk] is given,
//! # [voice.recognizer.vosk] # else PocketSphinx when built
//! # model_dir = "/opt/vosk-model-en"
//! # [voice.recognizer.pocketsphinx]
//! # reject_below_per_frame = -16.5
//! ```
//!
//! `conformance` (feature `testing`) is the suite every recognizer passes.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

pub mod conformance;
pub mod grammar;
pub mod lexicon;
#[cfg(feature = "pocketsphinx")]
pub mod pocketsphinx;
pub mod text;
#[cfg(feature = "vosk")]
pub mod vosk;

pub use grammar::{Grammar, Sentence};

use crate::NotInBuild;

/// What a recognizer heard in one utterance, for [`crate::dialog::Event::Heard`].
#[derive(Clone, Debug, PartialEq)]
pub struct Heard {
    /// The transcript, lowercase words. For rejected speech, the best guess (for the
    /// log and the transcript; the dialog does not act on it).
    pub text: String,
    /// Confidence in `[0, 1]`; 0 for rejected speech. PocketSphinx reports a doubtful
    /// request at 0.25–0.5, which the dialog asks about instead of acting on.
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
#[non_exhaustive]
pub enum AsrError {
    /// The backend is not in this build. Retrying does not help: rebuild with the
    /// feature it names, or choose another backend.
    #[error(transparent)]
    NotInBuild(#[from] NotInBuild),
    /// The model is missing or unusable (the message names the file); said at
    /// start-up. Retrying does not help: fix the path or install the model.
    #[error("speech model: {0}")]
    Model(String),
    /// The grammar could not be built or loaded (the message names the words). Retrying
    /// does not help: fix the destinations' names or the pronunciation dictionary.
    #[error("grammar: {0}")]
    Grammar(String),
    /// Decoding failed, or the typed input ended. The recognizer stays usable: the next
    /// utterance starts afresh.
    #[error("recognizer: {0}")]
    Decode(String),
    /// The typed input of the `text` recognizer could not be read. Retrying may help.
    #[error("cannot read the typed input")]
    Input {
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The recognizer library refused a call (Vosk: an audio buffer too long). The
    /// utterance is lost; the next one starts afresh.
    #[error("the {backend} recognizer failed while {what}")]
    Backend {
        /// The backend's name.
        backend: &'static str,
        /// What was being done.
        what: &'static str,
        /// The library's error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

/// A speech recognizer for one utterance at a time, 16 kHz mono signed 16-bit.
///
/// The contract (`conformance::recognizer_conformance`): confidence in `[0, 1]`, 0 for
/// a rejection; a [`begin`](Recognizer::begin) during an utterance abandons it; an
/// utterance fed in pieces is heard as when fed whole; a failed utterance leaves the
/// recognizer ready for the next one.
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

/// Debian's `pocketsphinx-en-us` model directory.
pub const DEBIAN_MODEL_DIR: &str = "/usr/share/pocketsphinx/model/en-us";

/// The default of [`PocketSphinxConfig::reject_below_per_frame`].
pub const DEFAULT_REJECT_BELOW_PER_FRAME: f64 = -4.0;

/// Settings of PocketSphinx: `backend = "pocketsphinx"`. Every field has a default
/// (Debian's model paths), so `backend` alone works.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PocketSphinxConfig {
    /// Acoustic model directory (`-hmm`).
    pub hmm_dir: PathBuf,
    /// Pronunciation dictionary (`-dict`).
    pub dict_path: PathBuf,
    /// Phone language model of the rejection pass (`-allphone`).
    pub phone_lm_path: PathBuf,
    /// Rejection: the acoustic log-likelihood ratio of the grammar path against a free
    /// phone loop, per 10 ms frame (score units; 0 means the grammar explains the audio
    /// as well as free phones). This threshold is for the sentences that act at once and
    /// have no threshold of their own in [`Self::acting_below_per_frame`] (yes, no,
    /// choices, resume), and applies to the sentence's *worst-matched word* (its own
    /// frames against the phone loop's): one forced word rejects it. `None`: no
    /// phone-loop pass (a grammar result is always accepted). Tuned on the tune split of the evaluation set
    /// (`scripts/tune-rejection.py`): the highest worst-word score of a wrong acting
    /// reading there, −4.98, plus a margin of 1.
    pub reject_below_per_frame: Option<f64>,
    /// The threshold for voice settings (speak faster, louder, less detail).
    pub reject_settings_below_per_frame: f64,
    /// The threshold for questions the wearer asks (where am I, repeat, help, how far,
    /// what is next): a false accept only makes waymark say something.
    pub reject_questions_below_per_frame: f64,
    /// The threshold for requests to go somewhere: a false accept only makes waymark ask
    /// "Shall I take you there?", which needs a "yes" at the strict threshold.
    pub reject_requests_below_per_frame: f64,
    /// Requests scoring from this up to the requests' threshold are reported as doubtful
    /// (confidence 0.25–0.5), and the dialog asks "Did you say …?". At or above the
    /// requests' threshold: no doubtful band (refused).
    pub ask_requests_above_per_frame: f64,
    /// Results with a lower confidence are reported as rejected (confidence 0).
    /// Default 0: only the rejection above, which maps onto confidence 0 … 1 above it.
    pub min_confidence: f32,
    /// Acting sentences with a threshold of their own, on the average ratio over the
    /// utterance (as the other classes); those without one are judged by their worst
    /// word against [`Self::reject_below_per_frame`].
    pub acting_below_per_frame: ActingThresholds,
    /// The method before the noise work, for side-by-side evaluation: every acting
    /// sentence judged by the average ratio against `reject_below_per_frame`, neither by
    /// its worst word nor by a threshold of its own. `docs/eval/old-method.toml` sets it
    /// with the old thresholds.
    pub acting_by_average: bool,
}

/// Per-intent thresholds for the sentences that act at once (average log-likelihood
/// ratio per frame over the utterance; `None`: judged by the worst-matched word against
/// [`PocketSphinxConfig::reject_below_per_frame`]).
///
/// The worst-word rule keeps chatter from acting but lets only about one real answer in
/// ten through (tune split), which is too strict for the commands that make the wearer
/// stop: a wearer who says "stop" must be heard. So the sentences that stop — "stop",
/// "cancel", "pause guidance" — have thresholds of their own on the average, set on the
/// tune split (clean, pink and babble at 10 dB): the highest score of a reading there
/// that was not what was said, plus a margin of 2, never more lenient than a request's
/// (−23.5): −33.4 for cancel/stop → −23.5, −2.8 for "pause guidance" → −0.5. The
/// sentences that commit or move — "yes", "no", a choice, "resume guidance" — stay on the
/// worst-word rule: with thresholds of their own on the average ("yes" at −23.5, where
/// the tune split's highest wrong reading was −49.7) the held-out set heard chatter as
/// "yes" once in pink noise at 15 dB, four times at 10 dB and twelve times at 5 dB.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ActingThresholds {
    /// "Yes", "yeah", "correct" …
    pub yes: Option<f64>,
    /// "No", "nope" …
    pub no: Option<f64>,
    /// "Cancel", "never mind" …
    pub cancel: Option<f64>,
    /// "Stop", "halt".
    pub stop: Option<f64>,
    /// "Pause guidance".
    pub pause: Option<f64>,
    /// "Resume guidance".
    pub resume: Option<f64>,
    /// "The first one", "option two" …
    pub choose: Option<f64>,
}

impl Default for ActingThresholds {
    fn default() -> Self {
        Self {
            yes: None,
            no: None,
            cancel: Some(-23.5),
            stop: Some(-23.5),
            pause: Some(-0.5),
            resume: None,
            choose: None,
        }
    }
}

impl ActingThresholds {
    /// The threshold of an acting intent (`None` for the others).
    pub fn of(&self, intent: &crate::intent::Intent) -> Option<f64> {
        use crate::intent::Intent;
        match intent {
            Intent::Yes => self.yes,
            Intent::No => self.no,
            Intent::Cancel => self.cancel,
            Intent::Stop => self.stop,
            Intent::Pause => self.pause,
            Intent::Resume => self.resume,
            Intent::Choose { .. } => self.choose,
            _ => None,
        }
    }
}

impl Default for PocketSphinxConfig {
    fn default() -> Self {
        Self {
            hmm_dir: PathBuf::from(DEBIAN_MODEL_DIR).join("en-us"),
            dict_path: PathBuf::from(DEBIAN_MODEL_DIR).join("cmudict-en-us.dict"),
            phone_lm_path: PathBuf::from(DEBIAN_MODEL_DIR).join("en-us-phone.lm.bin"),
            reject_below_per_frame: Some(DEFAULT_REJECT_BELOW_PER_FRAME),
            reject_settings_below_per_frame: -16.5,
            reject_questions_below_per_frame: -22.0,
            reject_requests_below_per_frame: -23.5,
            ask_requests_above_per_frame: -28.0,
            min_confidence: 0.0,
            acting_below_per_frame: ActingThresholds::default(),
            acting_by_average: false,
        }
    }
}

/// Settings of Vosk: `backend = "vosk"`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VoskConfig {
    /// The model directory (one with a lookahead graph, which accepts a grammar).
    pub model_dir: PathBuf,
    /// Results with a lower confidence (the lowest word confidence) are reported as
    /// rejected (default 0).
    #[serde(default)]
    pub min_confidence: f32,
}

/// Settings of the text recognizer (`backend = "text"`): none; it reads typed lines on
/// standard input, each heard with confidence 1.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TextRecognizerConfig {}

/// Settings of `backend = "auto"`: the candidates' own settings, each under its name.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AutoRecognizerConfig {
    /// Vosk, when a model is configured (`[voice.recognizer.vosk] model_dir = …`).
    pub vosk: Option<VoskConfig>,
    /// PocketSphinx (`[voice.recognizer.pocketsphinx]`).
    pub pocketsphinx: PocketSphinxConfig,
}

/// Picks and configures a recognizer: `[voice.recognizer] backend = "…"`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "backend", rename_all = "snake_case", deny_unknown_fields)]
pub enum RecognizerConfig {
    /// The best one built: Vosk when this build has it (feature `vosk`) and its settings
    /// are given, else PocketSphinx when this build has it (feature `pocketsphinx`), else
    /// [`AsrError::NotInBuild`] naming `pocketsphinx`. The default.
    Auto(AutoRecognizerConfig),
    /// PocketSphinx (feature `pocketsphinx`).
    Pocketsphinx(PocketSphinxConfig),
    /// Vosk (feature `vosk`).
    Vosk(VoskConfig),
    /// Typed lines on standard input ([`text::TextRecognizer`]; always built).
    Text(TextRecognizerConfig),
}

impl Default for RecognizerConfig {
    fn default() -> Self {
        Self::Auto(AutoRecognizerConfig::default())
    }
}

impl RecognizerConfig {
    /// The backend's name in the config.
    pub fn backend(&self) -> &'static str {
        match self {
            Self::Auto(_) => "auto",
            Self::Pocketsphinx(_) => "pocketsphinx",
            Self::Vosk(_) => "vosk",
            Self::Text(_) => "text",
        }
    }

    /// The backend `auto` picks in this build (other backends: themselves), by name.
    pub fn resolved_backend(&self) -> Result<&'static str, AsrError> {
        Ok(match self.choose()? {
            Choice::Text => "text",
            Choice::Pocketsphinx(_) => "pocketsphinx",
            Choice::Vosk(_) => "vosk",
        })
    }

    /// The pronunciation dictionary the recognizer will use, when it is one waymark can
    /// check words against ([`lexicon::Lexicon`]): PocketSphinx's, configured or picked by
    /// `auto`. `None` for Vosk (its model has its own vocabulary) and text.
    pub fn dictionary(&self) -> Option<&std::path::Path> {
        match self {
            Self::Pocketsphinx(c) => Some(&c.dict_path),
            Self::Auto(auto) if !(cfg!(feature = "vosk") && auto.vosk.is_some()) => {
                Some(&auto.pocketsphinx.dict_path)
            }
            _ => None,
        }
    }

    fn choose(&self) -> Result<Choice<'_>, AsrError> {
        Ok(match self {
            Self::Text(_) => Choice::Text,
            Self::Pocketsphinx(c) => Choice::Pocketsphinx(c),
            Self::Vosk(c) => Choice::Vosk(c),
            Self::Auto(auto) => match &auto.vosk {
                Some(v) if cfg!(feature = "vosk") => Choice::Vosk(v),
                _ if cfg!(feature = "pocketsphinx") => Choice::Pocketsphinx(&auto.pocketsphinx),
                _ => {
                    return Err(NotInBuild {
                        kind: "recognizer",
                        backend: "pocketsphinx",
                        feature: Some("pocketsphinx"),
                    }
                    .into());
                }
            },
        })
    }

    /// Makes the recognizer, restricted to `grammar`. Model problems are found here, at
    /// start-up ([`AsrError::Model`], [`AsrError::Grammar`]); a backend that is not
    /// compiled in is [`AsrError::NotInBuild`].
    pub fn open(&self, grammar: &Grammar) -> Result<Box<dyn Recognizer>, AsrError> {
        let choice = self.choose()?;
        tracing::info!(backend = self.resolved_backend()?, "opening the recognizer");
        let (inner, min): (Box<dyn Recognizer>, f32) = match choice {
            Choice::Text => (Box::new(text::TextRecognizer::stdin()), 0.0),
            Choice::Pocketsphinx(c) => (open_pocketsphinx(c, grammar)?, c.min_confidence),
            Choice::Vosk(c) => (open_vosk(c, grammar)?, c.min_confidence),
        };
        Ok(if min > 0.0 {
            Box::new(MinConfidence { inner, min })
        } else {
            inner
        })
    }
}

/// The backend a config opens, `auto` resolved.
enum Choice<'a> {
    Text,
    Pocketsphinx(&'a PocketSphinxConfig),
    Vosk(&'a VoskConfig),
}

#[cfg(feature = "pocketsphinx")]
fn open_pocketsphinx(
    cfg: &PocketSphinxConfig,
    grammar: &Grammar,
) -> Result<Box<dyn Recognizer>, AsrError> {
    Ok(Box::new(pocketsphinx::PocketSphinx::new(cfg, grammar)?))
}

#[cfg(not(feature = "pocketsphinx"))]
fn open_pocketsphinx(_: &PocketSphinxConfig, _: &Grammar) -> Result<Box<dyn Recognizer>, AsrError> {
    Err(NotInBuild {
        kind: "recognizer",
        backend: "pocketsphinx",
        feature: Some("pocketsphinx"),
    }
    .into())
}

#[cfg(feature = "vosk")]
fn open_vosk(cfg: &VoskConfig, grammar: &Grammar) -> Result<Box<dyn Recognizer>, AsrError> {
    Ok(Box::new(vosk::Vosk::new(&cfg.model_dir, grammar)?))
}

#[cfg(not(feature = "vosk"))]
fn open_vosk(_: &VoskConfig, _: &Grammar) -> Result<Box<dyn Recognizer>, AsrError> {
    Err(NotInBuild {
        kind: "recognizer",
        backend: "vosk",
        feature: Some("vosk"),
    }
    .into())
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
            toml::from_str("backend = \"pocketsphinx\"\nmin_confidence = 0.5").unwrap();
        let RecognizerConfig::Pocketsphinx(p) = &cfg else {
            panic!("{cfg:?}")
        };
        assert_eq!(p.min_confidence, 0.5);
        assert_eq!(p.hmm_dir, PocketSphinxConfig::default().hmm_dir);
        let text: RecognizerConfig = toml::from_str("backend = \"text\"").unwrap();
        assert_eq!(text, RecognizerConfig::Text(TextRecognizerConfig {}));
        let auto: RecognizerConfig = toml::from_str(
            "backend = \"auto\"\n[vosk]\nmodel_dir = \"/opt/vosk\"\n[pocketsphinx]\nmin_confidence = 0.25\n",
        )
        .unwrap();
        let RecognizerConfig::Auto(a) = &auto else {
            panic!("{auto:?}")
        };
        assert_eq!(
            a.vosk.as_ref().map(|v| v.model_dir.clone()),
            Some("/opt/vosk".into())
        );
        assert_eq!(a.pocketsphinx.min_confidence, 0.25);
        for cfg in [RecognizerConfig::default(), cfg, text, auto] {
            let written = toml::to_string(&cfg).unwrap();
            assert_eq!(toml::from_str::<RecognizerConfig>(&written).unwrap(), cfg);
        }
    }

    #[test]
    fn settings_of_another_backend_are_refused_by_name() {
        for (toml_text, key) in [
            ("backend = \"text\"\nmin_confidence = 0.5", "min_confidence"),
            (
                "backend = \"vosk\"\nmodel_dir = \"/m\"\nhmm_dir = \"/h\"",
                "hmm_dir",
            ),
            (
                "backend = \"pocketsphinx\"\nmodel_dir = \"/m\"",
                "model_dir",
            ),
            (
                "backend = \"auto\"\nvosk_model_dir = \"/m\"",
                "vosk_model_dir",
            ),
        ] {
            let err = toml::from_str::<RecognizerConfig>(toml_text).unwrap_err();
            assert!(
                err.to_string().contains(&format!("unknown field `{key}`")),
                "{toml_text}: {err}"
            );
        }
        let err = toml::from_str::<RecognizerConfig>("backend = \"vosk\"").unwrap_err();
        assert!(
            err.to_string().contains("missing field `model_dir`"),
            "{err}"
        );
    }

    #[test]
    fn backends_that_are_not_built_say_so() {
        let g = Grammar::for_sentences(&["yes".to_owned()]);
        let vosk = RecognizerConfig::Vosk(VoskConfig {
            model_dir: "/opt/vosk".into(),
            min_confidence: 0.0,
        });
        if !cfg!(feature = "vosk") {
            let err = vosk.open(&g).err().expect("vosk opened");
            assert_eq!(
                err.to_string(),
                "the vosk recognizer is not in this build; rebuild waymark with `--features vosk`"
            );
        }
        if !cfg!(feature = "pocketsphinx") {
            let cfg = RecognizerConfig::Pocketsphinx(PocketSphinxConfig::default());
            assert!(matches!(
                cfg.open(&g),
                Err(AsrError::NotInBuild(NotInBuild {
                    feature: Some("pocketsphinx"),
                    ..
                }))
            ));
            let err = RecognizerConfig::default()
                .open(&g)
                .err()
                .map(|e| e.to_string())
                .unwrap_or_default();
            assert!(err.contains("--features pocketsphinx"), "{err}");
        }
        // The text recognizer is always built.
        let text = RecognizerConfig::Text(TextRecognizerConfig {});
        assert_eq!(text.open(&g).unwrap().name(), "text");
    }

    #[test]
    fn auto_prefers_vosk_only_when_it_is_built_and_configured() {
        let auto = RecognizerConfig::default();
        let with_vosk = RecognizerConfig::Auto(AutoRecognizerConfig {
            vosk: Some(VoskConfig {
                model_dir: "/opt/vosk".into(),
                min_confidence: 0.0,
            }),
            ..AutoRecognizerConfig::default()
        });
        if cfg!(feature = "pocketsphinx") {
            assert_eq!(auto.resolved_backend().unwrap(), "pocketsphinx");
        }
        if cfg!(feature = "vosk") {
            assert_eq!(with_vosk.resolved_backend().unwrap(), "vosk");
        } else if cfg!(feature = "pocketsphinx") {
            assert_eq!(with_vosk.resolved_backend().unwrap(), "pocketsphinx");
        } else {
            assert!(with_vosk.resolved_backend().is_err());
        }
    }
}
