//! `waymark-voice`: words and sound.
//!
//! The dialog state machine, intent parsing, destination matching and the phrasing of
//! instructions into English. Depends on `waymark-maps` only.
//!
//! | module | holds |
//! |---|---|
//! | [`numbers`] | text normalisation, spoken numbers → digits |
//! | [`intent`] | recognised text → [`Intent`] |
//! | [`matching`] | place names → destination ids ([`Matcher`]) |
//! | [`prompt`] | what the dialog wants said ([`Prompt`]), as data |
//! | [`phrasing`] | the one place where English lives ([`Phraser`]) |
//! | [`dialog`] | the pure state machine ([`Dialog`]): events in, actions out |
//! | [`audio`] | [`audio::Pcm`] buffers, WAV files, resampling; live devices (`cpal`) |
//! | [`vad`] | voice-activity detection and endpointing of the live stream |
//! | [`asr`] | speech in: [`asr::Recognizer`] (pocketsphinx, vosk, text) |
//! | [`speech`] | speech out: [`speech::Synthesizer`], [`speech::Speaker`] (espeak, tts, text) |
//!
//! The speech backends have the same shape as the device backends of `waymark-backends`:
//! a config tagged by `backend` whose `open` returns the backend boxed behind its trait
//! ([`asr::RecognizerConfig`], [`speech::SynthesizerConfig`], [`speech::SpeakerConfig`]);
//! a backend whose feature is off opens to [`NotInBuild`], naming the feature; errors keep
//! the library's error as their source; and each kind's conformance suite
//! (`asr::conformance`, `speech::conformance`, public with the `testing` feature) is run
//! by every backend here.
#![deny(missing_docs)]

pub mod intent;
pub mod matching;
pub mod numbers;

pub use intent::Intent;
pub use matching::{MatchResult, Matcher};
pub mod dialog;
pub mod phrasing;
pub mod prompt;

pub mod asr;
pub mod audio;
#[cfg(all(feature = "vosk", waymark_lapack_first))]
mod lapack_first;
mod not_in_build;
pub mod speech;
pub mod vad;

pub use not_in_build::NotInBuild;

pub use dialog::{Action, Dialog, DialogConfig, Event, PlannedRoute, State, TurretRequest};
pub use phrasing::{Phraser, Units, Verbosity};
pub use prompt::{Device, Motion, Place, Priority, Prompt, Relative, Side, Target};
