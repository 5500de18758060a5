//! Voice-activity detection and endpointing: a live 16 kHz stream in, utterances out.
//!
//! No push-to-talk: the wearer just speaks. The [`Endpointer`] cuts the stream into
//! 10 ms frames and compares each frame's level with a running estimate of the
//! background noise. Speech *starts* when the level stays [`VadConfig::onset_db`] above
//! the noise for [`VadConfig::min_speech_s`]; the utterance then includes
//! [`VadConfig::pre_roll_s`] of audio before that point (the soft start of "yes"). It
//! *ends* once the level has been below the release threshold for
//! [`VadConfig::hangover_s`] — the pause that separates "take me to … room one oh four"
//! from the end of the sentence. The hangover is the largest part of the reply
//! latency, so it is short (0.25 s) and configurable.
//!
//! Levels are measured after a 200 Hz high-pass filter, which keeps the speech band and
//! drops the rumble of ventilation, traffic and the bass of pink noise. The noise floor
//! is the quietest 0.1 s block (its mean power) of the last [`VadConfig::floor_window_s`]
//! (minimum statistics): speech always has quiet gaps between words, so a long
//! sentence is never learned as noise, while a fan switched on is learned within that
//! window. During an utterance the floor may fall but not rise. Speech continues while
//! the level averaged over 30 ms stays [`VadConfig::release_db`] above the floor, so the
//! frame-to-frame flicker of steady noise does not hold an utterance open after the
//! wearer has stopped (before this, in pink noise at 10 dB an utterance ran on to the end
//! of the recording). A floor at digital silence is clamped to
//! [`VadConfig::min_level_dbfs`] so that the first syllable after silence is found.
//! [`VadConfig::legacy`] restores the earlier endpointer (frame minima, no pre-emphasis,
//! no smoothing) for side-by-side evaluation.
//!
//! Events are streamed so that the recognizer decodes while the wearer speaks:
//! [`VadEvent::Started`], then [`VadEvent::Audio`] chunks (the pre-roll first), then
//! [`VadEvent::Ended`] — or [`VadEvent::Discarded`] when the burst was too short to be
//! a word (a cough, a door).

/// Settings of the endpointer. Every field has a default.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VadConfig {
    /// Speech is this many dB above the noise floor.
    pub onset_db: f64,
    /// Speech continues while this many dB above the noise floor (hysteresis).
    pub release_db: f64,
    /// The noise floor is never assumed below this level (dB of full scale).
    pub min_level_dbfs: f64,
    /// This much loud audio (seconds, within a 2× window) starts an utterance.
    pub min_speech_s: f64,
    /// This much quiet (seconds) ends an utterance.
    pub hangover_s: f64,
    /// Audio before the detected start included in the utterance (seconds).
    pub pre_roll_s: f64,
    /// Utterances are cut at this length (seconds).
    pub max_utterance_s: f64,
    /// Utterances with less voiced time than this (seconds) are discarded.
    pub min_voiced_s: f64,
    /// The noise floor is the quietest 0.1 s block within this many seconds.
    pub floor_window_s: f64,
    /// The endpointer as it was before the noise work (floor from the quietest single
    /// frame, no pre-emphasis, no smoothing of the release level): for side-by-side
    /// evaluation only.
    pub legacy: bool,
}

impl Default for VadConfig {
    fn default() -> Self {
        Self {
            onset_db: 9.0,
            release_db: 5.0,
            min_level_dbfs: -60.0,
            min_speech_s: 0.06,
            hangover_s: 0.25,
            pre_roll_s: 0.25,
            max_utterance_s: 8.0,
            min_voiced_s: 0.12,
            floor_window_s: 2.5,
            legacy: false,
        }
    }
}

/// What the endpointer found.
#[derive(Clone, Debug, PartialEq)]
pub enum VadEvent {
    /// An utterance began (time of its first sample, pre-roll included, seconds on the
    /// stream's clock).
    Started {
        /// Stream time, seconds.
        start_s: f64,
    },
    /// Audio of the current utterance, in order.
    Audio(Vec<i16>),
    /// The utterance ended.
    Ended {
        /// Stream time of its first sample, seconds.
        start_s: f64,
        /// Stream time of the end of the last loud frame — when the wearer stopped
        /// speaking — seconds.
        speech_end_s: f64,
        /// Stream time at which the end was decided (`speech_end_s` + hangover).
        decided_s: f64,
    },
    /// The burst after [`VadEvent::Started`] was too short to be speech; drop it.
    Discarded,
}

/// Frame length, seconds.
const FRAME_S: f64 = 0.01;

/// Coefficients `[b0, b1, b2, a1, a2]` of a second-order Butterworth high-pass (the
/// bilinear transform of the analogue prototype).
fn butterworth_high_pass(cutoff_hz: f64, rate_hz: f64) -> [f64; 5] {
    let k = (std::f64::consts::PI * cutoff_hz / rate_hz).tan();
    let q = std::f64::consts::FRAC_1_SQRT_2;
    let norm = 1.0 / (1.0 + k / q + k * k);
    let b0 = norm;
    [
        b0,
        -2.0 * b0,
        b0,
        2.0 * (k * k - 1.0) * norm,
        (1.0 - k / q + k * k) * norm,
    ]
}

/// The streaming endpointer. Feed it any chunk sizes.
#[derive(Clone, Debug)]
pub struct Endpointer {
    cfg: VadConfig,
    frame_len: usize,
    rate: u32,
    pending: Vec<i16>,
    frames_seen: u64,
    floor_db: Option<f64>,
    /// Minima of the last 0.1 s blocks (dB), newest last, and of the current block.
    block_minima: std::collections::VecDeque<f64>,
    block_min: f64,
    /// Recent frames (for pre-roll and the onset window), newest last.
    recent: std::collections::VecDeque<(Vec<i16>, bool)>,
    state: Phase,
    /// High-pass coefficients `[b0, b1, b2, a1, a2]` and state `[x1, x2, y1, y2]`.
    hp: [f64; 5],
    hp_state: [f64; 4],
    /// The floor when the current utterance started.
    speech_floor_db: Option<f64>,
    /// Mean power of the current 0.1 s block so far, and its frames.
    block_power: f64,
    block_frames: u32,
    /// Powers of the last three frames (the release level's 30 ms average).
    smooth: [f64; 3],
}

#[derive(Clone, Debug)]
enum Phase {
    Quiet,
    Speech {
        start_frame: u64,
        last_loud_frame: u64,
        voiced_frames: u64,
    },
}

impl Endpointer {
    /// An endpointer for a stream at `sample_rate` Hz (16 000 for recognizers).
    pub fn new(cfg: VadConfig, sample_rate: u32) -> Self {
        let frame_len = ((f64::from(sample_rate) * FRAME_S).round() as usize).max(1);
        Self {
            cfg,
            frame_len,
            rate: sample_rate,
            pending: Vec::new(),
            frames_seen: 0,
            floor_db: None,
            block_minima: std::collections::VecDeque::new(),
            block_min: f64::INFINITY,
            recent: std::collections::VecDeque::new(),
            state: Phase::Quiet,
            hp: butterworth_high_pass(200.0, f64::from(sample_rate)),
            hp_state: [0.0; 4],
            speech_floor_db: None,
            block_power: 0.0,
            block_frames: 0,
            smooth: [0.0; 3],
        }
    }

    /// The settings.
    pub fn config(&self) -> &VadConfig {
        &self.cfg
    }

    /// Stream time of the audio consumed so far, seconds.
    pub fn now_s(&self) -> f64 {
        self.frames_seen as f64 * self.frame_s()
    }

    /// True between [`VadEvent::Started`] and the end of that utterance.
    pub fn in_speech(&self) -> bool {
        matches!(self.state, Phase::Speech { .. })
    }

    /// The current noise floor estimate, dB of full scale.
    pub fn noise_floor_dbfs(&self) -> Option<f64> {
        self.floor_db
    }

    fn frame_s(&self) -> f64 {
        self.frame_len as f64 / f64::from(self.rate)
    }

    fn frames(&self, seconds: f64) -> u64 {
        (seconds / self.frame_s()).round().max(1.0) as u64
    }

    /// Consumes samples; returns the events they complete.
    pub fn push(&mut self, samples: &[i16]) -> Vec<VadEvent> {
        let mut out = Vec::new();
        self.pending.extend_from_slice(samples);
        let mut start = 0;
        while self.pending.len() - start >= self.frame_len {
            let frame = self.pending[start..start + self.frame_len].to_vec();
            start += self.frame_len;
            self.frame(frame, &mut out);
        }
        self.pending.drain(..start);
        out
    }

    /// Ends the stream: an utterance in progress ends here.
    pub fn flush(&mut self) -> Vec<VadEvent> {
        let mut out = Vec::new();
        if !self.pending.is_empty() {
            let mut frame = std::mem::take(&mut self.pending);
            frame.resize(self.frame_len, 0);
            self.frame(frame, &mut out);
        }
        if let Phase::Speech {
            start_frame,
            last_loud_frame,
            voiced_frames,
        } = self.state
        {
            self.finish(start_frame, last_loud_frame, voiced_frames, &mut out);
        }
        out
    }

    /// Mean power of a frame (of full scale squared), after the high-pass.
    fn power(&mut self, frame: &[i16]) -> f64 {
        let mut sum = 0.0;
        for &x in frame {
            let y = self.high_pass(f64::from(x) / 32768.0);
            sum += y * y;
        }
        sum / frame.len().max(1) as f64
    }

    fn frame(&mut self, frame: Vec<i16>, out: &mut Vec<VadEvent>) {
        let index = self.frames_seen;
        let (level_db, release_db) = if self.cfg.legacy {
            let l = 20.0 * crate::audio::rms(&frame).max(1e-7).log10();
            (l, l)
        } else {
            let p = self.power(&frame);
            self.smooth = [self.smooth[1], self.smooth[2], p];
            let avg = self.smooth.iter().sum::<f64>() / 3.0;
            (10.0 * p.max(1e-14).log10(), 10.0 * avg.max(1e-14).log10())
        };
        let floor = self
            .floor_db
            .unwrap_or(level_db)
            .max(self.cfg.min_level_dbfs);
        let loud_onset = level_db > floor + self.cfg.onset_db;
        let loud_release = release_db > floor + self.cfg.release_db;
        self.frames_seen += 1;
        if self.cfg.legacy {
            self.track_floor(level_db);
        } else {
            self.track_block_floor(level_db);
        }

        match self.state {
            Phase::Quiet => {
                self.recent.push_back((frame, loud_onset));
                let window = (2 * self.frames(self.cfg.min_speech_s)) as usize;
                let pre_roll = self.frames(self.cfg.pre_roll_s) as usize;
                while self.recent.len() > pre_roll + window {
                    self.recent.pop_front();
                }
                let first_in_window = self.recent.len().saturating_sub(window);
                let loud = self
                    .recent
                    .iter()
                    .skip(first_in_window)
                    .filter(|(_, l)| *l)
                    .count() as u64;
                if loud_onset && loud >= self.frames(self.cfg.min_speech_s) {
                    // The utterance starts one pre-roll before the first loud frame of
                    // the onset window.
                    let first_loud = self
                        .recent
                        .iter()
                        .enumerate()
                        .skip(first_in_window)
                        .find(|(_, (_, l))| *l)
                        .map_or(first_in_window, |(i, _)| i);
                    let from = first_loud.saturating_sub(pre_roll);
                    self.recent.drain(..from);
                    let pre = self.recent.len() as u64;
                    let start_frame = (index + 1).saturating_sub(pre);
                    out.push(VadEvent::Started {
                        start_s: start_frame as f64 * self.frame_s(),
                    });
                    let audio: Vec<i16> = self.recent.drain(..).flat_map(|(f, _)| f).collect();
                    out.push(VadEvent::Audio(audio));
                    self.speech_floor_db = Some(floor);
                    self.state = Phase::Speech {
                        start_frame,
                        last_loud_frame: index,
                        voiced_frames: loud,
                    };
                }
            }
            Phase::Speech {
                start_frame,
                mut last_loud_frame,
                mut voiced_frames,
            } => {
                out.push(VadEvent::Audio(frame));
                if loud_release {
                    // The 30 ms average lags the speech by two frames.
                    let lag = if self.cfg.legacy { 0 } else { 2 };
                    last_loud_frame = last_loud_frame.max(index.saturating_sub(lag));
                    voiced_frames += 1;
                }
                let quiet_for = index - last_loud_frame;
                let length = index + 1 - start_frame;
                if quiet_for >= self.frames(self.cfg.hangover_s)
                    || length >= self.frames(self.cfg.max_utterance_s)
                {
                    self.finish(start_frame, last_loud_frame, voiced_frames, out);
                } else {
                    self.state = Phase::Speech {
                        start_frame,
                        last_loud_frame,
                        voiced_frames,
                    };
                }
            }
        }
    }

    /// Minimum statistics over blocks of 10 frames.
    fn track_floor(&mut self, level_db: f64) {
        self.block_min = self.block_min.min(level_db);
        if self.frames_seen.is_multiple_of(10) {
            self.block_minima.push_back(self.block_min);
            self.block_min = f64::INFINITY;
            let blocks = (self.cfg.floor_window_s / (10.0 * self.frame_s()))
                .round()
                .max(1.0);
            while self.block_minima.len() > blocks as usize {
                self.block_minima.pop_front();
            }
        }
        let m = self
            .block_minima
            .iter()
            .copied()
            .fold(self.block_min, f64::min);
        self.floor_db = Some(m);
    }

    /// Minimum statistics over the mean powers of blocks of 10 frames. During an
    /// utterance the floor in use never rises above the floor at its start, while the
    /// window keeps learning, so that a fan switched on is noise once the utterance is cut.
    fn track_block_floor(&mut self, level_db: f64) {
        self.block_power += 10f64.powf(level_db / 10.0);
        self.block_frames += 1;
        if self.block_frames < 10 {
            if self.floor_db.is_none() {
                self.floor_db = Some(level_db);
            }
            return;
        }
        let block_db = 10.0 * (self.block_power / 10.0).max(1e-14).log10();
        self.block_power = 0.0;
        self.block_frames = 0;
        self.block_minima.push_back(block_db);
        let blocks = (self.cfg.floor_window_s / (10.0 * self.frame_s()))
            .round()
            .max(1.0);
        while self.block_minima.len() > blocks as usize {
            self.block_minima.pop_front();
        }
        let window = self.block_minima.iter().copied().reduce(f64::min);
        self.floor_db = match (self.speech_floor_db, window) {
            (Some(at_start), Some(w)) if self.in_speech() => Some(w.min(at_start)),
            (_, w) => w,
        };
    }

    /// A second-order Butterworth high-pass at 200 Hz (the speech band over rumble).
    fn high_pass(&mut self, x: f64) -> f64 {
        let [b0, b1, b2, a1, a2] = self.hp;
        let [x1, x2, y1, y2] = self.hp_state;
        let y = b0 * x + b1 * x1 + b2 * x2 - a1 * y1 - a2 * y2;
        self.hp_state = [x, x1, y, y1];
        y
    }

    fn finish(
        &mut self,
        start_frame: u64,
        last_loud_frame: u64,
        voiced_frames: u64,
        out: &mut Vec<VadEvent>,
    ) {
        self.state = Phase::Quiet;
        self.recent.clear();
        if voiced_frames < self.frames(self.cfg.min_voiced_s) {
            out.push(VadEvent::Discarded);
            return;
        }
        out.push(VadEvent::Ended {
            start_s: start_frame as f64 * self.frame_s(),
            speech_end_s: (last_loud_frame + 1) as f64 * self.frame_s(),
            decided_s: self.now_s(),
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic white-ish noise (xorshift) at an RMS of `level` of full scale.
    fn noise(n: usize, level: f64, seed: &mut u64) -> Vec<i16> {
        (0..n)
            .map(|_| {
                *seed ^= *seed << 13;
                *seed ^= *seed >> 7;
                *seed ^= *seed << 17;
                let u = (*seed >> 11) as f64 / (1u64 << 53) as f64; // [0, 1)
                ((u * 2.0 - 1.0) * level * 3f64.sqrt() * 32768.0) as i16
            })
            .collect()
    }

    fn tone(n: usize, level: f64) -> Vec<i16> {
        (0..n)
            .map(|i| ((i as f64 * 0.2).sin() * level * 2f64.sqrt() * 32768.0) as i16)
            .collect()
    }

    fn run(ep: &mut Endpointer, samples: &[i16]) -> Vec<VadEvent> {
        let mut ev = Vec::new();
        for c in samples.chunks(333) {
            ev.extend(ep.push(c));
        }
        ev.extend(ep.flush());
        ev
    }

    fn utterances(ev: &[VadEvent]) -> Vec<(f64, f64)> {
        ev.iter()
            .filter_map(|e| match e {
                VadEvent::Ended {
                    start_s,
                    speech_end_s,
                    ..
                } => Some((*start_s, *speech_end_s)),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn two_words_in_noise_at_10_db_are_two_utterances_with_their_edges() {
        let mut seed = 7;
        let rate = 16_000usize;
        let mut s = noise(rate, 0.01, &mut seed);
        // "take me to room one oh four": 1.5 s with a 0.15 s pause inside.
        s.extend(
            tone(rate * 7 / 10, 0.0316)
                .iter()
                .zip(noise(rate * 7 / 10, 0.01, &mut seed))
                .map(|(a, b)| a.saturating_add(b)),
        );
        s.extend(noise(rate * 15 / 100, 0.01, &mut seed));
        s.extend(
            tone(rate * 65 / 100, 0.0316)
                .iter()
                .zip(noise(rate * 65 / 100, 0.01, &mut seed))
                .map(|(a, b)| a.saturating_add(b)),
        );
        s.extend(noise(2 * rate, 0.01, &mut seed));
        // "yes"
        s.extend(tone(rate * 3 / 10, 0.0316));
        s.extend(noise(rate, 0.01, &mut seed));
        let mut ep = Endpointer::new(VadConfig::default(), 16_000);
        let ev = run(&mut ep, &s);
        let u = utterances(&ev);
        assert_eq!(u.len(), 2, "{u:?}");
        assert!((u[0].0 - 0.75).abs() < 0.05, "pre-roll start {u:?}");
        assert!((u[0].1 - 2.5).abs() < 0.03, "end of speech {u:?}");
        assert!((u[1].1 - 4.8).abs() < 0.03, "{u:?}");
        // Every sample between start and end was delivered, in order.
        let audio: usize = ev
            .iter()
            .map(|e| match e {
                VadEvent::Audio(a) => a.len(),
                _ => 0,
            })
            .sum();
        assert!(
            audio >= ((2.5 - 0.75 + 0.25) * 16_000.0) as usize,
            "{audio}"
        );
    }

    #[test]
    fn the_end_is_decided_one_hangover_after_the_speech() {
        let rate = 16_000usize;
        let mut s = vec![0i16; rate];
        s.extend(tone(rate / 2, 0.05));
        s.extend(vec![0i16; rate]);
        let mut ep = Endpointer::new(VadConfig::default(), 16_000);
        let ev = run(&mut ep, &s);
        let ended = ev.iter().find_map(|e| match e {
            VadEvent::Ended {
                speech_end_s,
                decided_s,
                ..
            } => Some((*speech_end_s, *decided_s)),
            _ => None,
        });
        let Some((end, decided)) = ended else {
            panic!("no utterance in {ev:?}");
        };
        assert!((end - 1.5).abs() < 0.015, "{end}");
        assert!((decided - end - 0.25).abs() < 0.015, "{decided} {end}");
    }

    #[test]
    fn clicks_and_steady_noise_are_not_speech() {
        let mut seed = 3;
        let rate = 16_000usize;
        let mut s = noise(rate, 0.02, &mut seed);
        s.extend(tone(rate / 25, 0.3)); // a 40 ms click
        s.extend(noise(3 * rate, 0.02, &mut seed));
        let mut ep = Endpointer::new(VadConfig::default(), 16_000);
        let ev = run(&mut ep, &s);
        assert!(utterances(&ev).is_empty(), "{ev:?}");
        // A fan that starts is learned as noise, not taken for a 10 s utterance.
        let mut s = noise(rate, 0.002, &mut seed);
        s.extend(noise(15 * rate, 0.02, &mut seed));
        let ev = run(&mut ep, &s);
        let u = utterances(&ev);
        assert!(
            u.len() <= 1 && u.iter().all(|(a, b)| b - a <= 8.01),
            "{u:?}"
        );
        let tail = noise(2 * rate, 0.02, &mut seed);
        let ev = run(&mut ep, &tail);
        assert!(
            utterances(&ev).is_empty(),
            "the fan is still speech: {ev:?}"
        );
    }

    #[test]
    fn long_speech_is_cut_at_the_maximum() {
        let rate = 16_000usize;
        let s = tone(12 * rate, 0.05);
        let mut ep = Endpointer::new(VadConfig::default(), 16_000);
        let mut z = vec![0i16; rate / 2];
        z.extend(s);
        let ev = run(&mut ep, &z);
        let u = utterances(&ev);
        assert!(!u.is_empty());
        assert!(u.iter().all(|(a, b)| b - a <= 8.01), "{u:?}");
    }
}
