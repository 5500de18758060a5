//! The Vosk recognizer: libvosk with the grammar as a phrase list.
//!
//! Needs libvosk.so at build and run time (`scripts/fetch-vosk.sh DIR`,
//! `VOSK_LIB_DIR=DIR`; see `voice/build.rs`) and a model directory with a lookahead graph
//! (one that accepts a runtime grammar). Phrases with words the model does not know are
//! dropped with a warning; the model's `[unk]` word is added when it has one, so speech
//! outside the grammar can come out as `[unk]` instead of a command. A result that
//! contains `[unk]` or is not one of the phrases (Vosk may chain phrases) is rejected;
//! otherwise the confidence is the lowest word confidence.

use std::collections::BTreeSet;
use std::path::Path;

use crate::asr::{AsrError, Grammar, Heard, Recognizer};
use crate::audio::RATE_HZ;

/// The Vosk recognizer.
pub struct Vosk {
    // Declared before `model` so it is dropped first.
    recognizer: vosk::Recognizer,
    _model: vosk::Model,
    phrases: BTreeSet<String>,
}

impl Vosk {
    /// Loads the model in `model_dir` restricted to `grammar`. A missing or unusable
    /// model directory is [`AsrError::Model`]; a grammar none of whose phrases the model
    /// can say is [`AsrError::Grammar`].
    pub fn new(model_dir: &Path, grammar: &Grammar) -> Result<Self, AsrError> {
        if !model_dir.is_dir() {
            return Err(AsrError::Model(format!(
                "Vosk model directory not found: {}",
                model_dir.display()
            )));
        }
        vosk::set_log_level(vosk::LogLevel::Error);
        let path = model_dir.to_str().ok_or_else(|| {
            AsrError::Model(format!("model path is not UTF-8: {}", model_dir.display()))
        })?;
        let mut model = vosk::Model::new(path).ok_or_else(|| {
            AsrError::Model(format!(
                "Vosk could not load the model in {}",
                model_dir.display()
            ))
        })?;
        let mut phrases = BTreeSet::new();
        let mut unknown = BTreeSet::new();
        for phrase in grammar.phrases() {
            let missing: Vec<&str> = phrase
                .split_whitespace()
                .filter(|w| model.find_word(w).is_none())
                .collect();
            if missing.is_empty() {
                phrases.insert(phrase);
            } else {
                unknown.extend(missing.into_iter().map(str::to_owned));
            }
        }
        if !unknown.is_empty() {
            tracing::warn!(
                words = ?unknown,
                "phrases with words the Vosk model does not know are left out"
            );
        }
        if phrases.is_empty() {
            return Err(AsrError::Grammar(format!(
                "the Vosk model in {} knows none of the grammar's phrases",
                model_dir.display()
            )));
        }
        let mut list: Vec<String> = phrases.iter().cloned().collect();
        if model.find_word("[unk]").is_some() {
            list.push("[unk]".to_owned());
        }
        let mut recognizer = vosk::Recognizer::new_with_grammar(&model, RATE_HZ as f32, &list)
            .ok_or_else(|| AsrError::Grammar("Vosk could not build the grammar".into()))?;
        recognizer.set_words(true);
        Ok(Self {
            recognizer,
            _model: model,
            phrases,
        })
    }
}

impl Recognizer for Vosk {
    fn name(&self) -> &str {
        "vosk"
    }

    fn begin(&mut self) -> Result<(), AsrError> {
        self.recognizer.reset();
        Ok(())
    }

    fn feed(&mut self, pcm: &[i16]) -> Result<(), AsrError> {
        self.recognizer
            .accept_waveform(pcm)
            .map(|_| ())
            .map_err(|e| AsrError::Backend {
                backend: "vosk",
                what: "accepting audio",
                source: Box::new(e),
            })
    }

    fn end(&mut self) -> Result<Heard, AsrError> {
        let result = self.recognizer.final_result();
        let Some(single) = result.single() else {
            return Err(AsrError::Decode("vosk returned alternatives".into()));
        };
        let text = single.text.split_whitespace().collect::<Vec<_>>().join(" ");
        let known = self.phrases.contains(&text);
        let confidence = if known && !text.contains("[unk]") {
            single
                .result
                .iter()
                .map(|w| w.conf)
                .fold(1.0f32, f32::min)
                .clamp(f32::EPSILON, 1.0)
        } else {
            0.0
        };
        tracing::debug!(text, confidence, "vosk");
        Ok(Heard { text, confidence })
    }
}
