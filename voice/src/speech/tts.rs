//! A [`Speaker`] through speech-dispatcher, with the `tts` crate (feature `tts`).
//!
//! # Requirements
//! - Build: `libspeechd-dev` and `clang`. Run: `speech-dispatcher` and
//!   `speech-dispatcher-espeak-ng`, with a daemon **already running** and
//!   **`SPEECHD_ADDRESS`** naming it (`unix_socket:/run/…/speechd.sock`). Without that
//!   variable libspeechd autospawns a daemon of its own, which on a headless machine
//!   cannot open audio and never finishes an utterance; this speaker therefore refuses to
//!   start when the variable is unset. `packaging/speech-dispatcher/speechd.sh` starts a
//!   private headless daemon and prints the address.
//!
//! # How it never hangs
//! - The `tts` handle is not `Send`, so a named thread (`waymark-tts`) owns it; every
//!   request waits for that thread's answer with a timeout ([`INIT_TIMEOUT`] to connect,
//!   [`REPLY_TIMEOUT`] after). A daemon that accepts the connection but never answers
//!   gives [`SpeakError::Init`] after the timeout instead of blocking the caller.
//! - "Speaking" ends with the utterance-end (or -stop) callback of speech-dispatcher,
//!   matched by utterance id; polling the crate's `is_speaking` races.
//! - Each utterance has a deadline (twice its estimated length plus
//!   [`UTTERANCE_SLACK`]). If the very first utterance misses it, the daemon is taken as
//!   broken (no audio) and every later `speak` fails with [`SpeakError::Init`]; a later
//!   one that misses it is only logged and taken as finished.

use std::collections::VecDeque;
use std::path::Path;
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::{Duration, Instant};

use tts::{Tts, UtteranceId};

use super::text::estimate_duration_s;
use super::{SpeakError, Speaker, VoiceAdjust, VoiceSettings};

/// How long to wait for the connection, voice list and settings (the daemon starts its
/// espeak-ng module on the first connection, which takes seconds on a loaded machine).
pub const INIT_TIMEOUT: Duration = Duration::from_secs(10);
/// How long to wait for the speech thread's answer to a request.
pub const REPLY_TIMEOUT: Duration = Duration::from_secs(3);
/// Added to twice the estimated length of an utterance before it counts as stuck.
pub const UTTERANCE_SLACK: Duration = Duration::from_secs(3);

/// speech-dispatcher's espeak-ng module maps its rate −100…0…100 linearly onto these words
/// per minute (`EspeakMinRate`, `EspeakNormalRate`, `EspeakMaxRate` in
/// `modules/espeak-ng.conf`).
const SD_MIN_WPM: f32 = 80.0;
const SD_NORMAL_WPM: f32 = 170.0;
const SD_MAX_WPM: f32 = 449.0;

/// speech-dispatcher's rate (−100…100) for `wpm`, inverting the espeak-ng module's mapping.
pub fn speechd_rate(wpm: u32) -> f32 {
    let wpm = (wpm as f32).clamp(SD_MIN_WPM, SD_MAX_WPM);
    let r = if wpm < SD_NORMAL_WPM {
        (wpm - SD_NORMAL_WPM) / (SD_NORMAL_WPM - SD_MIN_WPM) * 100.0
    } else {
        (wpm - SD_NORMAL_WPM) / (SD_MAX_WPM - SD_NORMAL_WPM) * 100.0
    };
    r.clamp(-100.0, 100.0)
}

/// speech-dispatcher's pitch (−100…100) for espeak-ng's 0…100 (50 is normal).
pub fn speechd_pitch(pitch: u8) -> f32 {
    (f32::from(pitch.min(100)) * 2.0 - 100.0).clamp(-100.0, 100.0)
}

/// Maps `v` in −100…0…100 onto the crate's `(min, normal, max)` (which for
/// speech-dispatcher is the same range).
fn onto(v: f32, (min, normal, max): (f32, f32, f32)) -> f32 {
    let f = (v / 100.0).clamp(-1.0, 1.0);
    if f < 0.0 {
        normal + f * (normal - min)
    } else {
        normal + f * (max - normal)
    }
}

enum Request {
    Speak(String, Sender<Result<UtteranceId, SpeakError>>),
    Stop(Sender<Result<(), SpeakError>>),
    /// speech-dispatcher's rate and volume, each in −100…100.
    Voice {
        rate: f32,
        volume: f32,
        reply: Sender<Result<(), SpeakError>>,
    },
}

/// speech-dispatcher's volume (−100…100, where 100 is its normal and loudest) for the
/// wearer's volume factor: 1 is normal; quieter goes down linearly (0.5 is 0, the middle
/// of the range); louder than normal cannot be had from the daemon and stays at 100 (a
/// rig that needs it turns up its mixer).
pub fn speechd_volume(factor: f32) -> f32 {
    (100.0 - 200.0 * (1.0 - factor)).clamp(-100.0, 100.0)
}

/// What the callbacks and the caller share.
#[derive(Default)]
struct State {
    /// The utterance being said, and when it counts as stuck.
    current: Option<(UtteranceId, Instant)>,
    /// Utterances that ended before their id was known here (a fast daemon).
    ended_early: VecDeque<UtteranceId>,
    /// How many utterances ended or were stopped (callbacks).
    finished: u64,
}

fn lock(state: &Mutex<State>) -> MutexGuard<'_, State> {
    state.lock().unwrap_or_else(PoisonError::into_inner)
}

fn finished(state: &Mutex<State>, id: UtteranceId) {
    let mut s = lock(state);
    s.finished += 1;
    if s.current.is_some_and(|(cur, _)| cur == id) {
        s.current = None;
    } else {
        s.ended_early.push_back(id);
        while s.ended_early.len() > 32 {
            s.ended_early.pop_front();
        }
    }
}

/// Speaks through a running speech-dispatcher (see the [module docs](self)).
pub struct TtsSpeaker {
    requests: Option<Sender<Request>>,
    state: Arc<Mutex<State>>,
    exited: Receiver<()>,
    /// The configured rate; the wearer's changes are factors on it.
    base_rate_wpm: u32,
    rate_wpm: u32,
    /// Why the daemon is unusable, once we know.
    broken: Option<String>,
}

impl std::fmt::Debug for TtsSpeaker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TtsSpeaker")
            .field("rate_wpm", &self.rate_wpm)
            .field("broken", &self.broken)
            .finish_non_exhaustive()
    }
}

impl TtsSpeaker {
    /// Connects to the daemon at `SPEECHD_ADDRESS`, sets `cfg`'s rate, pitch and voice.
    ///
    /// Errors ([`SpeakError::Init`], all within [`INIT_TIMEOUT`]):
    /// `SPEECHD_ADDRESS` unset; its socket missing; the daemon refusing or not answering;
    /// no voices (the espeak-ng module is missing or failed); no voice matching
    /// `cfg.voice` (a speech-dispatcher voice name or a language tag such as `en-us`).
    pub fn new(cfg: &VoiceSettings) -> Result<Self, SpeakError> {
        let address = std::env::var("SPEECHD_ADDRESS").map_err(|_| {
            SpeakError::init(
                "tts",
                "speech-dispatcher: SPEECHD_ADDRESS is not set (start a daemon, e.g. \
                 packaging/speech-dispatcher/speechd.sh, and set \
                 SPEECHD_ADDRESS=unix_socket:PATH); not autospawning one",
            )
        })?;
        if let Some(path) = address.strip_prefix("unix_socket:")
            && !Path::new(path).exists()
        {
            return Err(SpeakError::init(
                "tts",
                format!("speech-dispatcher: no socket (is the daemon running?): {path}"),
            ));
        }
        let state = Arc::new(Mutex::new(State::default()));
        let (req_tx, req_rx) = mpsc::channel::<Request>();
        let (init_tx, init_rx) = mpsc::channel::<Result<(), SpeakError>>();
        let (exit_tx, exit_rx) = mpsc::channel::<()>();
        let thread_state = state.clone();
        let settings = cfg.clone();
        std::thread::Builder::new()
            .name("waymark-tts".to_owned())
            .spawn(move || {
                match connect(&settings, &thread_state) {
                    Ok(mut tts) => {
                        if init_tx.send(Ok(())).is_ok() {
                            serve(&mut tts, &req_rx);
                        }
                    }
                    Err(e) => {
                        let _ = init_tx.send(Err(e));
                    }
                }
                let _ = exit_tx.send(());
            })
            .map_err(|e| SpeakError::Init {
                backend: "tts",
                reason: "cannot start the speech thread".to_owned(),
                source: Some(Box::new(e)),
            })?;
        match init_rx.recv_timeout(INIT_TIMEOUT) {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(e),
            Err(_) => {
                // The thread is stuck inside libspeechd; it is left behind, detached.
                return Err(SpeakError::init(
                    "tts",
                    format!(
                        "speech-dispatcher did not answer within {} s: {address}",
                        INIT_TIMEOUT.as_secs()
                    ),
                ));
            }
        }
        tracing::info!(%address, "speaking through speech-dispatcher");
        Ok(Self {
            requests: Some(req_tx),
            state,
            exited: exit_rx,
            base_rate_wpm: cfg.clamped_rate_wpm(),
            rate_wpm: cfg.clamped_rate_wpm(),
            broken: None,
        })
    }

    /// How many utterances speech-dispatcher reported as finished or stopped.
    pub fn utterances_finished(&self) -> u64 {
        lock(&self.state).finished
    }

    fn request<T>(
        &mut self,
        make: impl FnOnce(Sender<Result<T, SpeakError>>) -> Request,
    ) -> Result<T, SpeakError> {
        if let Some(why) = &self.broken {
            return Err(SpeakError::init("tts", why.clone()));
        }
        let (tx, rx) = mpsc::channel();
        let sent = self
            .requests
            .as_ref()
            .is_some_and(|r| r.send(make(tx)).is_ok());
        if !sent {
            return Err(self.mark_broken("the speech thread has ended".to_owned()));
        }
        match rx.recv_timeout(REPLY_TIMEOUT) {
            Ok(Ok(v)) => Ok(v),
            Ok(Err(e)) => Err(e),
            Err(RecvTimeoutError::Timeout) => Err(self.mark_broken(format!(
                "speech-dispatcher did not answer within {} s",
                REPLY_TIMEOUT.as_secs()
            ))),
            Err(RecvTimeoutError::Disconnected) => {
                Err(self.mark_broken("the speech thread has ended".to_owned()))
            }
        }
    }

    fn mark_broken(&mut self, why: String) -> SpeakError {
        tracing::warn!("{why}");
        self.broken = Some(why.clone());
        SpeakError::init("tts", why)
    }
}

/// An error of the `tts` crate while starting, kept as the source.
fn init_failed(reason: &'static str) -> impl FnOnce(tts::Error) -> SpeakError {
    move |e| SpeakError::Init {
        backend: "tts",
        reason: format!("speech-dispatcher: {reason}"),
        source: Some(Box::new(e)),
    }
}

/// An error of the `tts` crate while speaking, kept as the source.
fn speak_failed(reason: &'static str) -> impl FnOnce(tts::Error) -> SpeakError {
    move |e| SpeakError::Speak {
        backend: "tts",
        reason: format!("speech-dispatcher: {reason}"),
        source: Some(Box::new(e)),
    }
}

/// Connects and configures; runs on the speech thread.
fn connect(cfg: &VoiceSettings, state: &Arc<Mutex<State>>) -> Result<Tts, SpeakError> {
    let mut tts =
        Tts::new(tts::Backends::SpeechDispatcher).map_err(init_failed("cannot connect"))?;
    let s = state.clone();
    tts.on_utterance_end(Some(Box::new(move |id| finished(&s, id))))
        .map_err(init_failed("cannot follow utterances"))?;
    let s = state.clone();
    tts.on_utterance_stop(Some(Box::new(move |id| finished(&s, id))))
        .map_err(init_failed("cannot follow utterances"))?;
    let rate = onto(
        speechd_rate(cfg.clamped_rate_wpm()),
        (tts.min_rate(), tts.normal_rate(), tts.max_rate()),
    );
    tts.set_rate(rate)
        .map_err(init_failed("cannot set the rate"))?;
    if let Some(p) = cfg.clamped_pitch() {
        let pitch = onto(
            speechd_pitch(p),
            (tts.min_pitch(), tts.normal_pitch(), tts.max_pitch()),
        );
        tts.set_pitch(pitch)
            .map_err(init_failed("cannot set the pitch"))?;
    }
    let voices = tts
        .voices()
        .map_err(init_failed("cannot list the voices"))?;
    if voices.is_empty() {
        return Err(SpeakError::init(
            "tts",
            "speech-dispatcher: no voices: is speech-dispatcher-espeak-ng installed and its \
             module running (see the daemon's log)?",
        ));
    }
    let want = cfg.voice.to_lowercase();
    let found = voices
        .iter()
        .find(|v| v.name().to_lowercase() == want || v.id().to_lowercase() == want)
        .or_else(|| {
            voices
                .iter()
                .find(|v| v.language().as_str().to_lowercase() == want)
        });
    match found {
        Some(v) => tts
            .set_voice(v)
            .map_err(init_failed("cannot set the voice"))?,
        None => {
            let mut names: Vec<String> = voices.iter().take(8).map(|v| v.name()).collect();
            names.sort();
            return Err(SpeakError::init(
                "tts",
                format!(
                    "speech-dispatcher: no voice {:?} (some there are: {})",
                    cfg.voice,
                    names.join(", ")
                ),
            ));
        }
    }
    Ok(tts)
}

/// Answers requests until the speaker is dropped; runs on the speech thread.
fn serve(tts: &mut Tts, requests: &Receiver<Request>) {
    for req in requests {
        match req {
            Request::Speak(text, reply) => {
                let r = match tts.speak(text, true) {
                    Ok(Some(id)) => Ok(id),
                    Ok(None) => Err(SpeakError::speak(
                        "tts",
                        "speech-dispatcher gave no utterance id",
                    )),
                    Err(e) => Err(speak_failed("cannot speak")(e)),
                };
                let _ = reply.send(r);
            }
            Request::Stop(reply) => {
                let _ = reply.send(tts.stop().map(|_| ()).map_err(speak_failed("cannot stop")));
            }
            Request::Voice {
                rate,
                volume,
                reply,
            } => {
                let rate = onto(rate, (tts.min_rate(), tts.normal_rate(), tts.max_rate()));
                let rated = tts
                    .set_rate(rate)
                    .map(|_| ())
                    .map_err(speak_failed("cannot set the rate"));
                let r = rated.and_then(|()| {
                    tts.set_volume(volume)
                        .map(|_| ())
                        .map_err(speak_failed("cannot set the volume"))
                });
                let _ = reply.send(r);
            }
        }
    }
}

impl Speaker for TtsSpeaker {
    fn name(&self) -> &str {
        "tts"
    }

    fn speak(&mut self, text: &str) -> Result<(), SpeakError> {
        let first = lock(&self.state).finished == 0;
        let estimate = estimate_duration_s(text, self.rate_wpm);
        let owned = text.to_owned();
        let id = self.request(|tx| Request::Speak(owned, tx))?;
        let deadline = Instant::now() + Duration::from_secs_f64(2.0 * estimate) + UTTERANCE_SLACK;
        let mut s = lock(&self.state);
        if let Some(i) = s.ended_early.iter().position(|&e| e == id) {
            s.ended_early.remove(i);
            s.current = None;
        } else {
            s.current = Some((id, deadline));
        }
        drop(s);
        if first {
            tracing::debug!("first utterance sent to speech-dispatcher");
        }
        Ok(())
    }

    fn is_speaking(&mut self) -> bool {
        let mut s = lock(&self.state);
        let Some((_, deadline)) = s.current else {
            return false;
        };
        if Instant::now() < deadline {
            return true;
        }
        s.current = None;
        let never_finished = s.finished == 0;
        drop(s);
        if never_finished {
            let _ = self.mark_broken(
                "speech-dispatcher never finished an utterance: it cannot play audio (check \
                 AudioOutputMethod and the daemon's log)"
                    .to_owned(),
            );
        } else {
            tracing::warn!("speech-dispatcher missed the end of an utterance; taking it as said");
        }
        false
    }

    fn stop(&mut self) -> Result<(), SpeakError> {
        lock(&self.state).current = None;
        self.request(Request::Stop)
    }

    /// "Speak faster", "quieter" …: the daemon's rate and volume for the next utterance
    /// (see [`speechd_rate`], [`speechd_volume`]); speaking times are estimated at the new
    /// rate. A daemon that refuses is logged; the voice stays as it was.
    fn adjust(&mut self, voice: VoiceAdjust) {
        let wpm = (self.base_rate_wpm as f32 * voice.rate).round() as u32;
        let wpm = wpm.clamp(super::MIN_RATE_WPM, super::MAX_RATE_WPM);
        let (rate, volume) = (speechd_rate(wpm), speechd_volume(voice.volume));
        match self.request(|reply| Request::Voice {
            rate,
            volume,
            reply,
        }) {
            Ok(()) => {
                self.rate_wpm = wpm;
                tracing::debug!(wpm, volume, "speech-dispatcher voice adjusted");
            }
            Err(e) => tracing::warn!("cannot change the voice: {e}"),
        }
    }
}

impl Drop for TtsSpeaker {
    fn drop(&mut self) {
        // Closing the channel ends the speech thread, which drops the connection.
        self.requests = None;
        if self.exited.recv_timeout(REPLY_TIMEOUT).is_err() {
            tracing::warn!("the speech thread did not end; leaving it behind");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn volumes_map_onto_the_daemon_range() {
        assert_eq!(speechd_volume(1.0), 100.0);
        assert_eq!(speechd_volume(0.5), 0.0);
        assert_eq!(speechd_volume(0.0), -100.0);
        assert_eq!(speechd_volume(1.5), 100.0);
    }

    #[test]
    fn rates_map_onto_the_module_range() {
        assert_eq!(speechd_rate(170), 0.0);
        assert_eq!(speechd_rate(80), -100.0);
        assert_eq!(speechd_rate(449), 100.0);
        assert_eq!(speechd_rate(10), -100.0);
        assert!(speechd_rate(160) < 0.0 && speechd_rate(160) > -20.0);
        assert_eq!(speechd_pitch(50), 0.0);
        assert_eq!(speechd_pitch(100), 100.0);
        assert!((onto(-100.0, (0.1, 1.0, 10.0)) - 0.1).abs() < 1e-6);
        assert_eq!(onto(50.0, (0.1, 1.0, 10.0)), 5.5);
        assert_eq!(onto(20.0, (-100.0, 0.0, 100.0)), 20.0);
    }
}
