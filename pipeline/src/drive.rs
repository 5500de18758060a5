//! The one loop that runs a [`NavigationSession`]: the localizer's poses, the wearer's
//! words and the clock in; prompts out to a speech output; and, in simulation, a walker
//! that obeys what it hears.
//!
//! ```text
//!  Localizer ──poses──┐                       ┌──► Mouth (text, WAV files, speaker)
//!  Ears (script, typed ├─► NavigationSession ─┤
//!   lines, or audio →  │   (dialog, planner,  └──► walker obeys (simulation)
//!   endpointer → ASR) ─┘    queue, phrasing)
//! ```
//!
//! Every front-end that guides someone runs this loop — `waymark demo` (scripted or typed
//! wearer, text out, simulated world), `waymark guide` (WAV or microphone in, prompt WAVs
//! or a speaker out), and later the console's route preview and the rig — with different
//! [`Ears`] and [`Mouth`]. The loop steps a clock of [`DriveOptions::step_s`]: the audio's
//! clock when the ears read a microphone (a read blocks until the samples arrived), a
//! simulated one otherwise, paced to the wall clock when [`DriveOptions::realtime`].
//!
//! The transcript ([`Entry`]) records everything heard, said, cut off and dropped, with
//! times; [`Journey`] is what happened, for tests and pictures. The loop also keeps its
//! own record of pose freshness (the stamp of the newest pose the localizer delivered), an
//! oracle independent of the dialog's, so tests can check that no movement prompt was
//! ever said on a stale pose.

use std::time::{Duration, Instant};

use nalgebra::Point2;
use waymark_backends::localizer::{FaultyDevice, Localizer, LocalizerError, LocalizerStatus};
use waymark_backends::sim::walker::{Walker, WalkerCommand};
use waymark_maps::pose::{Pose2, position};
use waymark_maps::route::Route;
use waymark_voice::asr::{AsrError, Heard, Recognizer};
use waymark_voice::prompt::{Device, Motion, Prompt};
use waymark_voice::vad::{Endpointer, VadEvent};

use crate::session::{Input, NavigationSession, Output, Utterance};

/// Something the wearer said, as the loop hands it to the session.
#[derive(Clone, Debug, PartialEq)]
pub struct Said {
    /// What was heard (empty and confidence 0 when the recognizer rejected it).
    pub heard: Heard,
    /// When the speech started and ended, seconds (audio only).
    pub speech_s: Option<(f64, f64)>,
    /// Wall time of the recognizer's final decoding step, milliseconds (audio only).
    pub decode_ms: Option<f64>,
}

/// Why the loop stopped with an error.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DriveError {
    /// The localizer failed (a device stopped); the source says which.
    #[error("the localizer failed")]
    Localizer(#[source] LocalizerError),
    /// The recognizer failed.
    #[error("the speech recognizer failed")]
    Recognizer(#[source] AsrError),
    /// The source of the wearer's words failed (a microphone vanished …).
    #[error("the wearer's input failed")]
    Ears(#[source] Box<dyn std::error::Error + Send + Sync>),
    /// The speech output failed.
    #[error("the speech output failed")]
    Mouth(#[source] Box<dyn std::error::Error + Send + Sync>),
    /// The speech output's device is gone and is being reopened ([`Mouth::lost`]): the
    /// prompt was not said. Not an error of the run: the loop drops the prompt and tells
    /// the session.
    #[error("the loudspeaker is lost: {0}")]
    MouthLost(String),
}

/// How often a lost audio device is opened again, seconds (as the localizer's camera
/// and turret).
pub const AUDIO_REOPEN_EVERY_S: f64 = 1.0;

/// Where the wearer's words come from.
pub trait Ears {
    /// What the wearer said up to `now_s`; called once per step of `dt_s` seconds.
    fn listen(&mut self, now_s: f64, dt_s: f64) -> Result<Vec<Said>, DriveError>;

    /// waymark asked the wearer something, finishing the question at `done_s` (a
    /// scripted wearer answers it after a pause).
    fn asked(&mut self, _done_s: f64) {}

    /// True once no more words will come (end of typed input): the loop ends.
    fn closed(&self) -> bool {
        false
    }

    /// True while the ears' device is lost and being reopened: the wearer cannot be
    /// heard (the loop tells the session, which stops movement prompts).
    fn lost(&self) -> bool {
        false
    }
}

/// A prompt that started playing.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Started {
    /// The file it was written to, if the output writes files.
    pub file: Option<String>,
    /// How long it plays, seconds, if the output knows.
    pub duration_s: Option<f64>,
}

/// Where prompts go.
pub trait Mouth {
    /// Starts saying `u` at `now_s`.
    fn start(&mut self, now_s: f64, u: &Utterance) -> Result<Started, DriveError>;
    /// Cuts off what plays.
    fn stop(&mut self, now_s: f64) -> Result<(), DriveError>;
    /// True while the prompt last started still plays at `now_s`.
    fn speaking(&mut self, now_s: f64) -> bool;

    /// True while the output's device is lost; a mouth that can reopen its device
    /// tries at `now_s` when it is time ([`AUDIO_REOPEN_EVERY_S`]). Called once per step.
    fn lost(&mut self, _now_s: f64) -> bool {
        false
    }
}

/// A scripted wearer: answers given in order whenever waymark asks something (after a
/// pause), and lines said at given times.
#[derive(Clone, Debug, Default)]
pub struct ScriptedWearer {
    answers: std::collections::VecDeque<String>,
    /// Timed lines, latest first (popped from the end).
    timed: Vec<(f64, String)>,
    due: Option<(f64, String)>,
    /// Seconds between a question and its answer.
    pub pause_s: f64,
}

/// A script line `@SECONDS TEXT` that is not well formed.
#[derive(Debug, thiserror::Error)]
#[error("a timed line is `@SECONDS TEXT` with a number of seconds, got `{0}`")]
pub struct ScriptError(pub String);

impl ScriptedWearer {
    /// A wearer saying `lines` in order when asked; `@SECONDS TEXT` says TEXT at that time.
    pub fn new(lines: &[String]) -> Result<Self, ScriptError> {
        let mut w = Self {
            pause_s: 1.0,
            ..Self::default()
        };
        for l in lines {
            if let Some(rest) = l.strip_prefix('@') {
                let (t, text) = rest.split_once(' ').ok_or_else(|| ScriptError(l.clone()))?;
                let t: f64 = t.parse().map_err(|_| ScriptError(l.clone()))?;
                if !t.is_finite() {
                    return Err(ScriptError(l.clone()));
                }
                w.timed.push((t, text.trim().to_string()));
            } else {
                w.answers.push_back(l.trim().to_string());
            }
        }
        w.timed.sort_by(|a, b| b.0.total_cmp(&a.0));
        Ok(w)
    }
}

impl Ears for ScriptedWearer {
    fn listen(&mut self, now_s: f64, _dt_s: f64) -> Result<Vec<Said>, DriveError> {
        let mut out = Vec::new();
        let said = |text: String| Said {
            heard: Heard {
                text,
                confidence: 1.0,
            },
            speech_s: None,
            decode_ms: None,
        };
        if self.due.as_ref().is_some_and(|(t, _)| *t <= now_s)
            && let Some((_, text)) = self.due.take()
        {
            out.push(said(text));
        }
        while self.timed.last().is_some_and(|(t, _)| *t <= now_s) {
            if let Some((_, text)) = self.timed.pop() {
                out.push(said(text));
            }
        }
        Ok(out)
    }

    fn asked(&mut self, done_s: f64) {
        if self.due.is_none()
            && let Some(a) = self.answers.pop_front()
        {
            self.due = Some((done_s + self.pause_s, a));
        }
    }
}

/// Typed lines from a channel (fed by a thread reading a terminal); closed when the
/// sender is dropped.
pub struct TypedWearer {
    rx: std::sync::mpsc::Receiver<String>,
    closed: bool,
}

impl TypedWearer {
    /// Lines from `rx`.
    pub fn new(rx: std::sync::mpsc::Receiver<String>) -> Self {
        Self { rx, closed: false }
    }
}

impl Ears for TypedWearer {
    fn listen(&mut self, _now_s: f64, _dt_s: f64) -> Result<Vec<Said>, DriveError> {
        let mut out = Vec::new();
        loop {
            match self.rx.try_recv() {
                Ok(text) => out.push(Said {
                    heard: Heard {
                        text,
                        confidence: 1.0,
                    },
                    speech_s: None,
                    decode_ms: None,
                }),
                Err(std::sync::mpsc::TryRecvError::Empty) => break,
                Err(std::sync::mpsc::TryRecvError::Disconnected) => {
                    self.closed = true;
                    break;
                }
            }
        }
        Ok(out)
    }

    fn closed(&self) -> bool {
        self.closed
    }
}

/// Where the wearer's audio comes from, 16 kHz mono.
pub trait AudioSource {
    /// Exactly `n` samples (blocking until they arrived, for a live device); `None` when
    /// the source has ended for good.
    fn read(
        &mut self,
        n: usize,
    ) -> Result<Option<Vec<i16>>, Box<dyn std::error::Error + Send + Sync>>;

    /// Opens the device again after [`AudioSource::read`] failed. `None` (the default):
    /// this source cannot be reopened (a file), so a read error ends the run; `Some(Ok)`:
    /// audio flows again; `Some(Err)`: still gone, asked again every
    /// [`AUDIO_REOPEN_EVERY_S`].
    fn reopen(&mut self) -> Option<Result<(), Box<dyn std::error::Error + Send + Sync>>> {
        None
    }

    /// Called instead of [`AudioSource::read`] while the device is lost, for the `n`
    /// samples a step would have read: a live source, whose reads are the loop's clock,
    /// waits that long so that the clock keeps the wall clock's pace.
    fn idle(&mut self, _n: usize) {}
}

/// Audio in: the endpointer finds utterances, the recognizer decodes them while they are
/// spoken.
pub struct AudioEars {
    source: Box<dyn AudioSource>,
    endpointer: Endpointer,
    recognizer: Box<dyn Recognizer>,
    in_utterance: bool,
    ended: bool,
    /// Since when the device is lost, and when to try reopening it next.
    lost: Option<(f64, f64)>,
    /// The endpointer's settings, for a fresh one after a loss.
    vad: waymark_voice::vad::VadConfig,
}

impl AudioEars {
    /// Ears on `source` with this endpointer and recognizer.
    pub fn new(
        source: Box<dyn AudioSource>,
        endpointer: Endpointer,
        recognizer: Box<dyn Recognizer>,
    ) -> Self {
        Self {
            vad: endpointer.config().clone(),
            source,
            endpointer,
            recognizer,
            in_utterance: false,
            ended: false,
            lost: None,
        }
    }

    /// The device failed at `now_s`: reopen at once; if that fails, it is lost.
    fn on_read_error(
        &mut self,
        now_s: f64,
        e: Box<dyn std::error::Error + Send + Sync>,
    ) -> Result<(), DriveError> {
        let Some(reopened) = self.source.reopen() else {
            return Err(DriveError::Ears(e));
        };
        // What was being said is lost with the device: nothing half-heard is acted on.
        if self.in_utterance {
            let _ = self.recognizer.end();
            self.in_utterance = false;
        }
        self.endpointer = Endpointer::new(self.vad.clone(), waymark_voice::audio::RATE_HZ);
        match reopened {
            Ok(()) => tracing::warn!("the microphone failed and was reopened at once: {e}"),
            Err(again) => {
                tracing::error!("the microphone is lost: {e} (reopening: {again})");
                self.lost = Some((now_s, now_s + AUDIO_REOPEN_EVERY_S));
            }
        }
        Ok(())
    }
}

impl Ears for AudioEars {
    fn listen(&mut self, now_s: f64, dt_s: f64) -> Result<Vec<Said>, DriveError> {
        let n = (dt_s * f64::from(waymark_voice::audio::RATE_HZ)).round() as usize;
        if let Some((since, next)) = self.lost {
            if now_s < next {
                self.source.idle(n);
                return Ok(Vec::new());
            }
            match self.source.reopen() {
                Some(Ok(())) => {
                    tracing::info!("the microphone works again after {:.1} s", now_s - since);
                    self.lost = None;
                }
                Some(Err(e)) => {
                    tracing::debug!("the microphone is still lost: {e}");
                    self.lost = Some((since, now_s + AUDIO_REOPEN_EVERY_S));
                    self.source.idle(n);
                    return Ok(Vec::new());
                }
                None => {
                    return Err(DriveError::Ears(
                        "the audio source stopped offering to reopen".into(),
                    ));
                }
            }
        }
        let samples = match self.source.read(n) {
            Ok(Some(s)) => s,
            Ok(None) => {
                self.ended = true;
                return Ok(Vec::new());
            }
            Err(e) => {
                self.on_read_error(now_s, e)?;
                return Ok(Vec::new());
            }
        };
        let mut out = Vec::new();
        for ev in self.endpointer.push(&samples) {
            match ev {
                VadEvent::Started { .. } => {
                    self.recognizer.begin().map_err(DriveError::Recognizer)?;
                    self.in_utterance = true;
                }
                VadEvent::Audio(a) => {
                    if self.in_utterance {
                        self.recognizer.feed(&a).map_err(DriveError::Recognizer)?;
                    }
                }
                VadEvent::Discarded => {
                    if self.in_utterance {
                        let _ = self.recognizer.end().map_err(DriveError::Recognizer)?;
                    }
                    self.in_utterance = false;
                }
                VadEvent::Ended {
                    start_s,
                    speech_end_s,
                    ..
                } => {
                    self.in_utterance = false;
                    let t0 = Instant::now();
                    let heard = self.recognizer.end().map_err(DriveError::Recognizer)?;
                    out.push(Said {
                        heard,
                        speech_s: Some((start_s, speech_end_s)),
                        decode_ms: Some(t0.elapsed().as_secs_f64() * 1e3),
                    });
                }
            }
        }
        Ok(out)
    }

    fn closed(&self) -> bool {
        self.ended
    }

    fn lost(&self) -> bool {
        self.lost.is_some()
    }
}

/// Prompts as text: each "plays" for the time a voice at `rate_wpm` would take (plus a
/// short tail), on the loop's clock.
#[derive(Clone, Debug)]
pub struct TextMouth {
    /// Speaking rate, words per minute.
    pub rate_wpm: f64,
    ends_s: f64,
}

impl TextMouth {
    /// A text output at `rate_wpm` words per minute.
    pub fn new(rate_wpm: f64) -> Self {
        Self {
            rate_wpm: if rate_wpm.is_finite() && rate_wpm > 0.0 {
                rate_wpm
            } else {
                160.0
            },
            ends_s: f64::NEG_INFINITY,
        }
    }

    /// How long `text` takes to say, seconds.
    pub fn duration_s(&self, text: &str) -> f64 {
        let words = text.split_whitespace().count().max(1) as f64;
        words * 60.0 / self.rate_wpm + 0.2
    }
}

impl Mouth for TextMouth {
    fn start(&mut self, now_s: f64, u: &Utterance) -> Result<Started, DriveError> {
        let d = self.duration_s(&u.spoken) / f64::from(u.voice.rate.max(0.1));
        self.ends_s = now_s + d;
        Ok(Started {
            file: None,
            duration_s: Some(d),
        })
    }

    fn stop(&mut self, now_s: f64) -> Result<(), DriveError> {
        self.ends_s = self.ends_s.min(now_s);
        Ok(())
    }

    fn speaking(&mut self, now_s: f64) -> bool {
        now_s < self.ends_s
    }
}

/// Opens a speaker again after its device was lost.
pub type ReopenSpeaker = Box<
    dyn FnMut()
        -> Result<Box<dyn waymark_voice::speech::Speaker>, waymark_voice::speech::SpeakError>,
>;

/// A live speaker (speech-dispatcher, or cpal playback of a synthesizer): it knows when it
/// has finished.
///
/// With a way to reopen it ([`SpeakerMouth::reopening`]), a failure of the speaker
/// ([`Speaker::check`](waymark_voice::speech::Speaker::check), or a prompt that cannot
/// start) makes it *lost* rather than ending the run: prompts are dropped meanwhile and
/// the speaker is opened again every [`AUDIO_REOPEN_EVERY_S`].
pub struct SpeakerMouth {
    speaker: Box<dyn waymark_voice::speech::Speaker>,
    reopen: Option<ReopenSpeaker>,
    /// Since when the speaker is lost, and when to try again.
    lost: Option<(f64, f64)>,
}

impl SpeakerMouth {
    /// A mouth on `speaker`; its failures end the run.
    pub fn new(speaker: Box<dyn waymark_voice::speech::Speaker>) -> Self {
        Self {
            speaker,
            reopen: None,
            lost: None,
        }
    }

    /// A mouth on `speaker` that reopens it with `reopen` when its device is lost.
    pub fn reopening(
        speaker: Box<dyn waymark_voice::speech::Speaker>,
        reopen: ReopenSpeaker,
    ) -> Self {
        Self {
            speaker,
            reopen: Some(reopen),
            lost: None,
        }
    }

    fn lose(&mut self, now_s: f64, e: &dyn std::fmt::Display) {
        tracing::error!("the loudspeaker is lost: {e}");
        self.lost = Some((now_s, now_s + AUDIO_REOPEN_EVERY_S));
    }
}

impl Mouth for SpeakerMouth {
    fn start(&mut self, now_s: f64, u: &Utterance) -> Result<Started, DriveError> {
        if self.lost.is_some() {
            return Err(DriveError::MouthLost("being reopened".into()));
        }
        self.speaker.adjust(u.voice);
        match self.speaker.speak(&u.spoken) {
            Ok(()) => Ok(Started::default()),
            Err(e) if self.reopen.is_some() => {
                self.lose(now_s, &e);
                Err(DriveError::MouthLost(e.to_string()))
            }
            Err(e) => Err(DriveError::Mouth(Box::new(e))),
        }
    }

    fn stop(&mut self, _now_s: f64) -> Result<(), DriveError> {
        if self.lost.is_some() {
            return Ok(());
        }
        self.speaker
            .stop()
            .map_err(|e| DriveError::Mouth(Box::new(e)))
    }

    fn speaking(&mut self, _now_s: f64) -> bool {
        self.lost.is_none() && self.speaker.is_speaking()
    }

    fn lost(&mut self, now_s: f64) -> bool {
        let Some(reopen) = self.reopen.as_mut() else {
            return false;
        };
        match self.lost {
            None => {
                if let Err(e) = self.speaker.check() {
                    self.lose(now_s, &e);
                }
            }
            Some((since, next)) if now_s >= next => match reopen() {
                Ok(s) => {
                    tracing::info!("the loudspeaker works again after {:.1} s", now_s - since);
                    self.speaker = s;
                    self.lost = None;
                }
                Err(e) => {
                    tracing::debug!("the loudspeaker is still lost: {e}");
                    self.lost = Some((since, now_s + AUDIO_REOPEN_EVERY_S));
                }
            },
            Some(_) => {}
        }
        self.lost.is_some()
    }
}

/// One line of the transcript.
#[derive(Clone, Debug, PartialEq)]
pub enum Entry {
    /// The wearer's words reached the session.
    Heard {
        /// When, seconds.
        t_s: f64,
        /// What.
        said: Said,
    },
    /// A prompt started playing.
    Said {
        /// When, seconds.
        t_s: f64,
        /// The prompt's words as displayed.
        text: String,
        /// The words synthesised (numbers spelled as said).
        spoken: String,
        /// The file it was written to, if any.
        file: Option<String>,
        /// How long it plays, seconds, if known.
        duration_s: Option<f64>,
    },
    /// A prompt was cut off.
    Cut {
        /// When, seconds.
        t_s: f64,
        /// Its words.
        text: String,
        /// Why.
        reason: &'static str,
    },
    /// A prompt was never said.
    Dropped {
        /// When, seconds.
        t_s: f64,
        /// Its words.
        text: String,
        /// Why.
        reason: &'static str,
    },
    /// A note from the loop (not spoken): the localizer lost or found a marker, a route.
    Note {
        /// When, seconds.
        t_s: f64,
        /// What.
        text: String,
    },
}

impl Entry {
    /// When it happened, seconds.
    pub fn t_s(&self) -> f64 {
        match self {
            Entry::Heard { t_s, .. }
            | Entry::Said { t_s, .. }
            | Entry::Cut { t_s, .. }
            | Entry::Dropped { t_s, .. }
            | Entry::Note { t_s, .. } => *t_s,
        }
    }
}

impl std::fmt::Display for Entry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Entry::Heard { t_s, said } => {
                let h = &said.heard;
                match (said.speech_s, said.decode_ms) {
                    (Some((a, b)), Some(ms)) => {
                        let what = if h.rejected() { "rejected" } else { "heard   " };
                        write!(
                            f,
                            "[{t_s:7.2} s] {what}: {:?} (confidence {:.2}; speech {a:.2}–{b:.2} s; decoded in {ms:.0} ms)",
                            h.text, h.confidence
                        )
                    }
                    _ => write!(f, "[{t_s:7.2} s] wearer  : {}", h.text),
                }
            }
            Entry::Said {
                t_s,
                text,
                file,
                duration_s,
                ..
            } => match (file, duration_s) {
                (Some(name), Some(d)) => {
                    write!(f, "[{t_s:7.2} s] said    : {text} ({name}, {d:.1} s)")
                }
                _ => write!(f, "[{t_s:7.2} s] said    : {text}"),
            },
            Entry::Cut { t_s, text, reason } => {
                write!(f, "[{t_s:7.2} s] cut off : {text} ({reason})")
            }
            Entry::Dropped { t_s, text, reason } => {
                write!(f, "[{t_s:7.2} s] dropped : {text} ({reason})")
            }
            Entry::Note { t_s, text } => write!(f, "[{t_s:7.2} s]   (sim) : {text}"),
        }
    }
}

/// The reply latency of one accepted utterance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Latency {
    /// From the end of speech to the endpoint decision (the hangover), milliseconds.
    pub endpoint_ms: f64,
    /// Decoding, dialog, phrasing and the start of the reply, wall milliseconds.
    pub compute_ms: f64,
}

impl Latency {
    /// End of speech to the start of the reply, milliseconds.
    pub fn total_ms(&self) -> f64 {
        self.endpoint_ms + self.compute_ms
    }
}

/// How the loop runs.
#[derive(Clone, Debug)]
pub struct DriveOptions {
    /// The clock's step, seconds (0.01: one endpointer frame).
    pub step_s: f64,
    /// Give up after this much time, seconds.
    pub max_time_s: f64,
    /// Pace the clock to the wall clock (typed input, a rig's devices; a microphone
    /// paces itself). A loop that falls behind the wall clock takes a longer step to
    /// catch up, so that the run's clock never lags the devices' (a camera frame is
    /// never stamped after the loop's now).
    pub realtime: bool,
    /// Set from outside (a signal handler) to end the run at once: the prompt playing
    /// is cut, the localizer parks its devices, and [`Drive::run`] returns the journey
    /// with [`Journey::interrupted`] set.
    pub stop: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
    /// The staleness limit of the loop's own freshness record (the dialog's
    /// `stale_after_s`), seconds.
    pub stale_after_s: f64,
}

impl Default for DriveOptions {
    fn default() -> Self {
        Self {
            step_s: 0.01,
            max_time_s: 300.0,
            realtime: false,
            stale_after_s: 0.5,
            stop: None,
        }
    }
}

/// What happened in a run.
#[derive(Clone, Debug, Default)]
pub struct Journey {
    /// Every line, in order.
    pub entries: Vec<Entry>,
    /// Every prompt said, with its time and whether the newest pose the localizer had
    /// delivered was fresh then (the loop's own record, not the dialog's).
    pub prompts: Vec<(f64, Prompt, bool)>,
    /// True when the arrival prompt was said.
    pub arrived: bool,
    /// The destination of the last route.
    pub destination_id: Option<String>,
    /// The last route.
    pub route: Option<Route>,
    /// Time at the end, seconds.
    pub duration_s: f64,
    /// The walker's true track (simulation only).
    pub track: Vec<Pose2>,
    /// The time of each pose of [`Journey::track`], seconds.
    pub track_t_s: Vec<f64>,
    /// How often the walker bumped into a wall (simulation only).
    pub bumps: u32,
    /// Latencies of the replies that started at once after an accepted utterance.
    pub latencies: Vec<Latency>,
    /// True when the run was ended from outside ([`DriveOptions::stop`]).
    pub interrupted: bool,
    /// What the localizer counted (frames, poses, hand-overs, re-acquisitions, faults).
    pub localizer: waymark_backends::localizer::LocalizerCounts,
}

impl Journey {
    /// Length of the walked track, metres.
    pub fn walked_m(&self) -> f64 {
        self.track
            .windows(2)
            .map(|w| (position(&w[1]) - position(&w[0])).norm())
            .sum()
    }

    /// The texts said, in order.
    pub fn said(&self) -> Vec<&str> {
        self.entries
            .iter()
            .filter_map(|e| match e {
                Entry::Said { text, .. } => Some(text.as_str()),
                _ => None,
            })
            .collect()
    }
}

/// The parts of one run.
pub struct Drive<'a> {
    /// The session.
    pub session: NavigationSession,
    /// Where poses come from.
    pub localizer: Box<dyn Localizer>,
    /// The simulated wearer's body, when the world is simulated: it obeys every prompt
    /// when it starts playing.
    pub walker: Option<Walker>,
    /// Where the wearer's words come from.
    pub ears: &'a mut dyn Ears,
    /// Where prompts go.
    pub mouth: &'a mut dyn Mouth,
    /// How the loop runs.
    pub options: DriveOptions,
    /// Called with every transcript line as it happens (printing live).
    pub on_entry: Option<&'a mut dyn FnMut(&Entry)>,
}

fn walker_command(m: Motion) -> WalkerCommand {
    match m {
        Motion::TurnLeft => WalkerCommand::TurnLeft,
        Motion::TurnRight => WalkerCommand::TurnRight,
        Motion::Walk => WalkerCommand::Walk,
        Motion::Halt => WalkerCommand::Halt,
        Motion::Veer { angle_rad } => WalkerCommand::Veer { angle_rad },
        Motion::TurnBy { angle_rad } => WalkerCommand::TurnBy { angle_rad },
    }
}

struct Run<'a> {
    d: Drive<'a>,
    j: Journey,
    now_s: f64,
    last_stamp_s: Option<f64>,
    tracking: bool,
    arrival_playing: bool,
    arrival_played: bool,
    /// (endpoint ms, compute ms so far, wall start) of the utterance waiting for a reply.
    pending_latency: Option<(f64, Instant)>,
    /// The devices that have failed and are not back, in the order they failed.
    faults: Vec<Device>,
    /// The mouth's device is lost (prompts are dropped, the walker hears nothing).
    mouth_lost: bool,
}

fn spoken_device(d: FaultyDevice) -> Device {
    match d {
        FaultyDevice::Turret => Device::Turret,
        _ => Device::Camera,
    }
}

fn device_name(d: Device) -> &'static str {
    match d {
        Device::Turret => "turret",
        Device::Microphone => "microphone",
        Device::Speaker => "loudspeaker",
        _ => "camera",
    }
}

impl Run<'_> {
    fn log(&mut self, e: Entry) {
        if let Some(f) = self.d.on_entry.as_mut() {
            f(&e);
        }
        self.j.entries.push(e);
    }

    fn fresh(&self) -> bool {
        self.last_stamp_s
            .is_some_and(|s| s <= self.now_s && self.now_s - s <= self.d.options.stale_after_s)
    }

    fn act(&mut self, outputs: Vec<Output>) -> Result<(), DriveError> {
        let now = self.now_s;
        for o in outputs {
            match o {
                Output::Say(u) => {
                    let started = if self.mouth_lost {
                        Err(DriveError::MouthLost("being reopened".into()))
                    } else {
                        self.d.mouth.start(now, &u)
                    };
                    let started = match started {
                        Ok(s) => s,
                        Err(DriveError::MouthLost(why)) => {
                            // Unheard: the walker does not obey it, and the session is
                            // told at once (its prompts stop until the speaker is back).
                            tracing::debug!("prompt not said, the loudspeaker is lost: {why}");
                            self.mouth_lost = true;
                            self.log(Entry::Dropped {
                                t_s: now,
                                text: u.text,
                                reason: "the loudspeaker is lost",
                            });
                            continue;
                        }
                        Err(e) => return Err(e),
                    };
                    if let Some((endpoint_ms, t0)) = self.pending_latency.take() {
                        self.j.latencies.push(Latency {
                            endpoint_ms,
                            compute_ms: t0.elapsed().as_secs_f64() * 1e3,
                        });
                    }
                    let fresh = self.fresh();
                    self.j.prompts.push((now, u.prompt.clone(), fresh));
                    if let Some(w) = self.d.walker.as_mut()
                        && let Some(m) = u.prompt.motion()
                    {
                        w.command(walker_command(m), now);
                    }
                    if u.prompt.expects_answer() {
                        // A scripted wearer answers once the question has been said.
                        self.d.ears.asked(now + started.duration_s.unwrap_or(0.0));
                    }
                    self.arrival_playing = u.prompt.is_arrival();
                    self.j.arrived |= self.arrival_playing;
                    self.log(Entry::Said {
                        t_s: now,
                        text: u.text,
                        spoken: u.spoken,
                        file: started.file,
                        duration_s: started.duration_s,
                    });
                }
                Output::Cut { text, reason } => {
                    self.d.mouth.stop(now)?;
                    self.arrival_playing = false;
                    self.log(Entry::Cut {
                        t_s: now,
                        text,
                        reason: reason.words(),
                    });
                }
                Output::Dropped { text, reason } => self.log(Entry::Dropped {
                    t_s: now,
                    text,
                    reason: reason.words(),
                }),
                Output::PointTurret(request) => {
                    tracing::debug!(?request, "turret request");
                }
                Output::Routed(planned) => {
                    let text = format!(
                        "route to {}: {:.1} m, {} waypoints",
                        planned.destination_id,
                        planned.route.length_m,
                        planned.route.waypoints.len()
                    );
                    self.j.destination_id = Some(planned.destination_id);
                    self.j.route = Some(planned.route);
                    self.log(Entry::Note { t_s: now, text });
                }
                Output::Finished => {}
            }
        }
        Ok(())
    }

    /// Tells the session when a device fails or works again: the localizer's camera or
    /// turret, the ears' microphone, the mouth's loudspeaker.
    fn device_changes(&mut self, now: f64) -> Result<(), DriveError> {
        self.mouth_lost = self.d.mouth.lost(now);
        let mut failed = Vec::new();
        if let LocalizerStatus::DeviceFault { device, .. } = self.d.localizer.status() {
            failed.push(spoken_device(device));
        }
        if self.d.ears.lost() {
            failed.push(Device::Microphone);
        }
        if self.mouth_lost {
            failed.push(Device::Speaker);
        }
        let back: Vec<Device> = self
            .faults
            .iter()
            .copied()
            .filter(|d| !failed.contains(d))
            .collect();
        let new: Vec<Device> = failed
            .iter()
            .copied()
            .filter(|d| !self.faults.contains(d))
            .collect();
        self.faults.retain(|d| failed.contains(d));
        for d in back {
            self.log(Entry::Note {
                t_s: now,
                text: format!("{} working again", device_name(d)),
            });
            let out = self.d.session.handle(
                now,
                Input::Device {
                    device: d,
                    working: true,
                },
            );
            self.act(out)?;
        }
        for d in new {
            self.faults.push(d);
            self.log(Entry::Note {
                t_s: now,
                text: format!("{} stopped", device_name(d)),
            });
            let out = self.d.session.handle(
                now,
                Input::Device {
                    device: d,
                    working: false,
                },
            );
            self.act(out)?;
        }
        Ok(())
    }

    fn step(&mut self, dt: f64) -> Result<(), DriveError> {
        self.now_s += dt;
        let now = self.now_s;
        if let Some(w) = self.d.walker.as_mut() {
            w.step(dt, now);
        }
        let polled = self.d.localizer.poll(now).map_err(DriveError::Localizer)?;
        self.device_changes(now)?;
        match polled {
            Some(est) => {
                if !self.tracking {
                    self.tracking = true;
                    self.log(Entry::Note {
                        t_s: now,
                        text: "marker in view".into(),
                    });
                }
                self.last_stamp_s = Some(est.stamp_s);
                let out = self.d.session.handle(now, Input::Pose(est));
                self.act(out)?;
            }
            None => {
                if self.tracking
                    && matches!(self.d.localizer.status(), LocalizerStatus::Searching { .. })
                {
                    self.tracking = false;
                    self.log(Entry::Note {
                        t_s: now,
                        text: "no marker in view".into(),
                    });
                    let out = self.d.session.handle(now, Input::PoseLost);
                    self.act(out)?;
                }
            }
        }
        for said in self.d.ears.listen(now, dt)? {
            let endpoint_ms = said
                .speech_s
                .map_or(0.0, |(_, end)| (now - end).max(0.0) * 1e3);
            let t0 = Instant::now() - Duration::from_secs_f64(said.decode_ms.unwrap_or(0.0) / 1e3);
            let (text, confidence) = (said.heard.text.clone(), said.heard.confidence);
            let accepted = self.d.session.dialog().acts_on(confidence) && !said.heard.rejected();
            self.log(Entry::Heard { t_s: now, said });
            let out = self
                .d
                .session
                .handle(now, Input::Heard { text, confidence });
            self.act(out)?;
            self.pending_latency = accepted.then_some((endpoint_ms, t0));
        }
        let speaking = self.d.mouth.speaking(now);
        if !speaking && self.arrival_playing {
            self.arrival_playing = false;
            self.arrival_played = true;
        }
        let out = self.d.session.handle(now, Input::Tick { speaking });
        self.act(out)?;
        if self.pending_latency.is_some() && self.d.mouth.speaking(now) {
            // The reply waits behind a prompt already playing: not a latency sample.
            self.pending_latency = None;
        }
        Ok(())
    }
}

impl Drive<'_> {
    /// Runs until the arrival prompt has played, the ears close, or the time limit.
    pub fn run(self) -> Result<Journey, DriveError> {
        let mut r = Run {
            d: self,
            j: Journey::default(),
            now_s: 0.0,
            last_stamp_s: None,
            tracking: false,
            arrival_playing: false,
            arrival_played: false,
            pending_latency: None,
            faults: Vec::new(),
            mouth_lost: false,
        };
        let out = r.d.session.handle(0.0, Input::Start);
        r.act(out)?;
        let wall = Instant::now();
        let stop = r.d.options.stop.clone();
        let stopped = || {
            stop.as_ref()
                .is_some_and(|s| s.load(std::sync::atomic::Ordering::SeqCst))
        };
        while r.now_s < r.d.options.max_time_s && !r.arrival_played && !r.d.ears.closed() {
            if stopped() {
                r.j.interrupted = true;
                break;
            }
            let step_s = r.d.options.step_s;
            let dt = if r.d.options.realtime {
                // Behind the wall clock: one longer step catches up (at most 0.25 s, so
                // that the walker and the endpointer still take sensible steps).
                (wall.elapsed().as_secs_f64() - r.now_s).clamp(step_s, 0.25)
            } else {
                step_s
            };
            r.step(dt)?;
            if r.d.options.realtime {
                let target = Duration::from_secs_f64(r.now_s);
                if let Some(wait) = target.checked_sub(wall.elapsed()) {
                    std::thread::sleep(wait);
                }
            }
        }
        if r.j.interrupted {
            // Quiet at once, then the turret home; a failure to park is logged, not
            // fatal: the program is ending either way.
            let now = r.now_s;
            r.d.mouth.stop(now)?;
            r.log(Entry::Note {
                t_s: now,
                text: "interrupted: speech cut, turret parked".into(),
            });
            if let Err(e) = r.d.localizer.park() {
                tracing::warn!("could not park the turret: {e}");
            }
        }
        r.j.localizer = r.d.localizer.counts();
        r.j.duration_s = r.now_s;
        if let Some(w) = r.d.walker.as_ref() {
            r.j.track = w.track().iter().map(|p| p.pose).collect();
            r.j.track_t_s = w.track().iter().map(|p| p.t_s).collect();
            r.j.bumps = w.bumps();
        }
        Ok(r.j)
    }
}

/// The distance from `at` to the goal of `destination_id` among `destinations`.
pub fn distance_to_goal(
    destinations: &[waymark_maps::destination::Destination],
    destination_id: &str,
    at: Point2<f64>,
) -> Option<f64> {
    destinations
        .iter()
        .find(|d| d.id == destination_id)
        .map(|d| (d.goal() - at).norm())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};

    use waymark_voice::speech::{SpeakError, Speaker, VoiceAdjust};

    use super::*;

    /// A speaker whose device is unplugged while `broken` is set.
    struct Headset {
        broken: Arc<AtomicBool>,
        said: Arc<AtomicU32>,
    }

    impl Speaker for Headset {
        fn name(&self) -> &str {
            "headset"
        }
        fn speak(&mut self, _text: &str) -> Result<(), SpeakError> {
            if self.broken.load(Ordering::SeqCst) {
                return Err(SpeakError::speak("test", "unplugged"));
            }
            self.said.fetch_add(1, Ordering::SeqCst);
            Ok(())
        }
        fn is_speaking(&mut self) -> bool {
            false
        }
        fn stop(&mut self) -> Result<(), SpeakError> {
            Ok(())
        }
        fn check(&mut self) -> Result<(), SpeakError> {
            if self.broken.load(Ordering::SeqCst) {
                Err(SpeakError::speak("test", "unplugged"))
            } else {
                Ok(())
            }
        }
    }

    fn utterance() -> Utterance {
        Utterance {
            text: "Go straight.".into(),
            spoken: "Go straight.".into(),
            prompt: Prompt::Stop,
            voice: VoiceAdjust::default(),
        }
    }

    #[test]
    fn a_lost_speaker_is_reopened_every_second_and_says_nothing_meanwhile() {
        let broken = Arc::new(AtomicBool::new(false));
        let said = Arc::new(AtomicU32::new(0));
        let reopens = Arc::new(AtomicU32::new(0));
        let headset = || Headset {
            broken: broken.clone(),
            said: said.clone(),
        };
        let mut mouth = SpeakerMouth::reopening(Box::new(headset()), {
            let (broken, said, reopens) = (broken.clone(), said.clone(), reopens.clone());
            Box::new(move || {
                reopens.fetch_add(1, Ordering::SeqCst);
                if broken.load(Ordering::SeqCst) {
                    Err(SpeakError::speak("test", "no such device"))
                } else {
                    Ok(Box::new(Headset {
                        broken: broken.clone(),
                        said: said.clone(),
                    }) as Box<dyn Speaker>)
                }
            })
        });
        assert!(!mouth.lost(0.0));
        mouth.start(0.0, &utterance()).unwrap();
        broken.store(true, Ordering::SeqCst);
        // Found by the check, before any prompt fails.
        assert!(mouth.lost(0.5));
        assert!(matches!(
            mouth.start(0.6, &utterance()),
            Err(DriveError::MouthLost(_))
        ));
        let mut t = 0.5;
        while t < 3.0 {
            assert!(mouth.lost(t));
            t += 0.01;
        }
        // Tried at 1.5 and 2.5 s, not at every step.
        assert_eq!(reopens.load(Ordering::SeqCst), 2);
        broken.store(false, Ordering::SeqCst);
        assert!(mouth.lost(3.0));
        assert!(!mouth.lost(3.6));
        mouth.start(3.7, &utterance()).unwrap();
        assert_eq!(said.load(Ordering::SeqCst), 2);

        // Without a way to reopen, a failure is the run's error, as before.
        let mut plain = SpeakerMouth::new(Box::new(headset()));
        broken.store(true, Ordering::SeqCst);
        assert!(!plain.lost(0.0));
        assert!(matches!(
            plain.start(0.0, &utterance()),
            Err(DriveError::Mouth(_))
        ));
    }

    struct Broken;

    impl AudioSource for Broken {
        fn read(
            &mut self,
            _n: usize,
        ) -> Result<Option<Vec<i16>>, Box<dyn std::error::Error + Send + Sync>> {
            Err("unreadable".into())
        }
    }

    #[test]
    fn a_source_that_cannot_reopen_ends_the_run_with_its_error() {
        let rec = waymark_voice::asr::RecognizerConfig::Text(Default::default())
            .open(&waymark_voice::asr::grammar::Grammar::for_dialog(&[]))
            .unwrap();
        let mut ears = AudioEars::new(
            Box::new(Broken),
            Endpointer::new(waymark_voice::vad::VadConfig::default(), 16_000),
            rec,
        );
        assert!(matches!(ears.listen(0.01, 0.01), Err(DriveError::Ears(_))));
        assert!(!ears.lost());
    }
}
