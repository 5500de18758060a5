//! `waymark guide`: the navigation loop with real speech in and out.
//!
//! The world is the demo's (the simulated building, the sim localizer and a simulated
//! walker that follows the prompts) unless a configuration says otherwise; what is new
//! here is the voice:
//!
//! ```text
//! audio ─► Endpointer ─► Recognizer ─► Dialog ─► PromptQueue ─► Synthesizer/Speaker ─► sound
//!  (WAV file or mic)    (pocketsphinx/vosk)      (priorities, barge-in)   (espeak/tts)
//! ```
//!
//! * `--voice wav --input IN.wav`: the scripted mode. The WAV is the wearer's side of
//!   the conversation on the simulated clock (then silence); every prompt is synthesised
//!   into `DIR/NNN.wav` and `DIR/transcript.txt` says what was heard and said, when.
//!   The walker obeys a prompt when it starts playing; a prompt "plays" for its
//!   synthesised duration, so a "Stop." queued behind a long sentence is late, as it
//!   would be for a person — which is why the queue puts safety first.
//! * `--voice mic`: live, through cpal (feature `cpal`), in real time.
//! * `--voice text`: typed lines, spoken output printed (no audio features needed).
//!
//! Latency, as measured here, is from the end of the wearer's speech to the first sample
//! of the reply: the endpointer's hangover (simulated time) plus the computing time of
//! decoding, the dialog and synthesis (wall time, measured).

use std::collections::HashMap;
use std::io::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, bail};
use clap::{Args, ValueEnum};
use waymark_voice::asr::{Heard, Recognizer};
use waymark_voice::audio::{self, Pcm, RATE_HZ};
use waymark_voice::dialog::Action;
use waymark_voice::prompt::Prompt;
use waymark_voice::speech::Synthesizer;
use waymark_voice::speech::queue::{Playback, PromptQueue, Queued};
use waymark_voice::vad::{Endpointer, VadEvent};

use crate::config::Config;
use crate::demo::{self, DemoArgs, Simulation, Speaker};

/// Where the wearer's voice comes from and where waymark's goes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum VoiceMode {
    /// A WAV file in, numbered prompt WAVs and a transcript out (simulated clock).
    Wav,
    /// The microphone and the loudspeaker, live (feature `cpal`).
    Mic,
    /// Typed lines in, printed prompts out.
    Text,
}

/// Arguments of `waymark guide`.
#[derive(Args, Debug, Clone)]
pub struct GuideArgs {
    /// Where speech comes from and goes to.
    #[arg(long, value_enum, default_value_t = VoiceMode::Wav)]
    pub voice: VoiceMode,
    /// The wearer's side of the conversation (`--voice wav`): a WAV file, any PCM format
    /// (converted to 16 kHz mono).
    #[arg(long, value_name = "IN.wav")]
    pub input: Option<PathBuf>,
    /// Folder for the prompt WAVs, transcript.txt and guide.png.
    #[arg(long, default_value = "guide-out")]
    pub out: PathBuf,
    /// Where the wearer starts, `X,Y,HEADING` (metres, degrees); as `demo`.
    #[arg(long, default_value = demo::DEFAULT_START, allow_hyphen_values = true)]
    pub start: String,
    /// A stretch of simulated time without markers, `START:END` seconds, or `none`.
    #[arg(long, default_value = "none")]
    pub blackout: String,
    /// Give up after this much simulated time, seconds.
    #[arg(long, default_value_t = 300.0)]
    pub max_time_s: f64,
    /// Seed of the walker's and the localizer's noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

impl Default for GuideArgs {
    fn default() -> Self {
        Self {
            voice: VoiceMode::Wav,
            input: None,
            out: PathBuf::from("guide-out"),
            start: demo::DEFAULT_START.to_string(),
            blackout: "none".to_string(),
            max_time_s: 300.0,
            seed: 1,
        }
    }
}

impl GuideArgs {
    fn demo_args(&self) -> DemoArgs {
        DemoArgs {
            interactive: self.voice != VoiceMode::Wav,
            say: Vec::new(),
            blackout: self.blackout.clone(),
            start: self.start.clone(),
            out: self.out.clone(),
            max_time_s: self.max_time_s,
            seed: self.seed,
        }
    }
}

/// One line of the guide's transcript.
#[derive(Clone, Debug, PartialEq)]
pub enum Entry {
    /// The recognizer accepted an utterance.
    Heard {
        /// Time the endpoint was decided, seconds.
        t_s: f64,
        /// What was heard.
        heard: Heard,
        /// When the speech started and ended, seconds.
        speech_s: (f64, f64),
        /// Wall time of the final decoding step, milliseconds.
        decode_ms: f64,
    },
    /// A prompt started playing.
    Said {
        /// Time, seconds.
        t_s: f64,
        /// The file it was written to (scripted mode).
        file: Option<String>,
        /// The text as displayed.
        text: String,
        /// What was synthesised (numbers in words).
        spoken: String,
        /// Its length, seconds.
        duration_s: f64,
    },
    /// A prompt was cut off.
    Cut {
        /// Time, seconds.
        t_s: f64,
        /// The prompt's text.
        text: String,
        /// Why: barge-in or a safety prompt.
        reason: &'static str,
    },
    /// A queued prompt was not said.
    Dropped {
        /// Time, seconds.
        t_s: f64,
        /// The prompt's text.
        text: String,
        /// Why.
        reason: &'static str,
    },
    /// A note from the simulation (not spoken).
    Note {
        /// Time, seconds.
        t_s: f64,
        /// What.
        text: String,
    },
}

impl std::fmt::Display for Entry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Entry::Heard {
                t_s,
                heard,
                speech_s,
                decode_ms,
            } => {
                let what = if heard.rejected() {
                    "rejected"
                } else {
                    "heard   "
                };
                write!(
                    f,
                    "[{t_s:7.2} s] {what}: {:?} (confidence {:.2}; speech {:.2}–{:.2} s; decoded in {decode_ms:.0} ms)",
                    heard.text, heard.confidence, speech_s.0, speech_s.1
                )
            }
            Entry::Said {
                t_s,
                file,
                text,
                duration_s,
                ..
            } => match file {
                Some(name) => write!(
                    f,
                    "[{t_s:7.2} s] said    : {text} ({name}, {duration_s:.1} s)"
                ),
                None => write!(f, "[{t_s:7.2} s] said    : {text}"),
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
    /// Decoding, dialog, phrasing and synthesis of the reply, wall milliseconds.
    pub compute_ms: f64,
}

impl Latency {
    /// End of speech to the first sample of the reply, milliseconds.
    pub fn total_ms(&self) -> f64 {
        self.endpoint_ms + self.compute_ms
    }
}

/// What a scripted run produced.
#[derive(Debug)]
pub struct GuideRun {
    /// Every line, in order.
    pub entries: Vec<Entry>,
    /// The prompt files written, with the text each was synthesised from (speakable).
    pub prompt_files: Vec<(PathBuf, String)>,
    /// Latencies of the replies that started at once (not queued behind another prompt).
    pub latencies: Vec<Latency>,
    /// The walk.
    pub outcome: demo::Outcome,
}

/// The step of the scripted loop: one endpointer frame, seconds.
const STEP_S: f64 = 0.01;

/// One endpointed, decoded utterance.
struct Utterance {
    heard: Heard,
    /// When the endpoint was decided, seconds.
    decided_s: f64,
    /// Start and end of the speech, seconds.
    speech_s: (f64, f64),
    /// Wall time of the final decoding step, milliseconds.
    decode_ms: f64,
}

/// The voice side of the loop, shared by the scripted and the live mode.
struct Voice {
    endpointer: Endpointer,
    recognizer: Box<dyn Recognizer>,
    queue: PromptQueue,
    /// The newest prompt for each text, to obey it when it plays.
    prompts: HashMap<String, Prompt>,
    entries: Vec<Entry>,
    in_utterance: bool,
}

impl Voice {
    fn note_sim(&mut self, sim: &Simulation, from: usize) {
        for line in &sim.transcript()[from..] {
            if line.speaker == Speaker::Note {
                self.entries.push(Entry::Note {
                    t_s: line.t_s,
                    text: line.text.clone(),
                });
            }
        }
    }

    /// Runs actions: `Say` goes to the queue, the rest to the simulation.
    fn execute(&mut self, sim: &mut Simulation, actions: Vec<Action>) {
        let mut todo: std::collections::VecDeque<Action> = actions.into();
        while let Some(a) = todo.pop_front() {
            match a {
                Action::Say(prompt) => {
                    let text = sim.phrase(&prompt);
                    tracing::debug!(t_s = sim.now_s(), text, "queued");
                    self.queue
                        .push(text.clone(), prompt.priority(), sim.now_s());
                    self.prompts.insert(text, prompt);
                }
                other => todo.extend(sim.act(other)),
            }
        }
    }

    /// Feeds audio; returns accepted/rejected utterances with their timing.
    fn listen(&mut self, samples: &[i16]) -> anyhow::Result<Vec<Utterance>> {
        let mut out = Vec::new();
        for ev in self.endpointer.push(samples) {
            match ev {
                VadEvent::Started { .. } => {
                    self.recognizer.begin().context("the recognizer failed")?;
                    self.in_utterance = true;
                }
                VadEvent::Audio(a) => {
                    if self.in_utterance {
                        self.recognizer.feed(&a).context("the recognizer failed")?;
                    }
                }
                VadEvent::Discarded => {
                    if self.in_utterance {
                        let _ = self.recognizer.end().context("the recognizer failed")?;
                    }
                    self.in_utterance = false;
                }
                VadEvent::Ended {
                    start_s,
                    speech_end_s,
                    decided_s,
                } => {
                    self.in_utterance = false;
                    let t0 = Instant::now();
                    let heard = self.recognizer.end().context("the recognizer failed")?;
                    let decode_ms = t0.elapsed().as_secs_f64() * 1e3;
                    out.push(Utterance {
                        heard,
                        decided_s,
                        speech_s: (start_s, speech_end_s),
                        decode_ms,
                    });
                }
            }
        }
        Ok(out)
    }
}

/// The recognizer of `[voice.recognizer]`, restricted to the dialog's grammar for the
/// demo building's destinations (both the scripted and the live mode).
pub fn open_recognizer(cfg: &Config) -> anyhow::Result<Box<dyn Recognizer>> {
    let grammar = waymark_voice::asr::grammar::Grammar::for_dialog(
        &waymark_backends::sim::building::demo_building().destinations,
    );
    cfg.voice
        .recognizer
        .open(&grammar)
        .context("cannot start the speech recognizer")
}

/// Where the wearer's audio comes from, 16 kHz mono.
pub trait Source {
    /// Up to `n` samples; `None` when the source has ended for good.
    fn read(&mut self, n: usize) -> anyhow::Result<Option<Vec<i16>>>;
}

/// A WAV file, then silence for ever (the simulation decides when to stop).
pub struct PcmSource {
    pcm: Pcm,
    cursor: usize,
}

impl PcmSource {
    /// A source reading `pcm` (16 kHz mono).
    pub fn new(pcm: Pcm) -> anyhow::Result<Self> {
        if pcm.sample_rate != RATE_HZ {
            bail!(
                "the input must be {RATE_HZ} Hz (got {} Hz); read it with audio::wav::read_16k",
                pcm.sample_rate
            );
        }
        Ok(Self { pcm, cursor: 0 })
    }
}

impl Source for PcmSource {
    fn read(&mut self, n: usize) -> anyhow::Result<Option<Vec<i16>>> {
        let from = self.cursor.min(self.pcm.samples.len());
        let to = (self.cursor + n).min(self.pcm.samples.len());
        let mut c = self.pcm.samples[from..to].to_vec();
        c.resize(n, 0);
        self.cursor += n;
        Ok(Some(c))
    }
}

/// Where prompts go.
pub enum Output {
    /// Synthesised into numbered WAV files; a prompt plays for its duration on the
    /// simulated clock.
    Files {
        /// The synthesizer.
        synth: Box<dyn Synthesizer>,
        /// The folder.
        dir: PathBuf,
    },
    /// Said through a live speaker (cpal playback of a synthesizer, or tts).
    Live(Box<dyn waymark_voice::speech::Speaker>),
}

/// A prompt that is playing.
struct Playing {
    queued: Queued,
    /// End on the simulated clock (files), or `None` when the speaker knows (live).
    ends_s: Option<f64>,
    arrival: bool,
}

/// The loop of `waymark guide`: audio from `source`, prompts to `output`, the world of
/// the demo. The clock is the audio's (samples read / 16 kHz): real time with a
/// microphone, as fast as the CPU allows with a file. Returns when the arrival prompt
/// has played, when the source ends, or at the time limit.
pub fn run_loop(
    cfg: &Config,
    args: &GuideArgs,
    source: &mut dyn Source,
    recognizer: Box<dyn Recognizer>,
    mut output: Output,
) -> anyhow::Result<GuideRun> {
    let dir = match &output {
        Output::Files { dir, .. } => dir.clone(),
        Output::Live(_) => args.out.clone(),
    };
    std::fs::create_dir_all(&dir)
        .with_context(|| format!("cannot create output folder {}", dir.display()))?;
    let mut sim = Simulation::new(cfg, &args.demo_args())?;
    let mut voice = Voice {
        endpointer: Endpointer::new(cfg.voice.vad.clone(), RATE_HZ),
        recognizer,
        queue: PromptQueue::new(cfg.voice.queue.clone()),
        prompts: HashMap::new(),
        entries: Vec::new(),
        in_utterance: false,
    };
    let mut files = Vec::new();
    let mut latencies = Vec::new();
    let mut playing: Option<Playing> = None;
    let mut pending_latency: Option<(f64, f64)> = None; // (endpoint_ms, compute so far)
    let mut arrival_played = false;
    let step = (STEP_S * f64::from(RATE_HZ)).round() as usize;
    let mut seen_lines = 0usize;

    let start = sim.start();
    voice.execute(&mut sim, start);
    while sim.now_s() < args.max_time_s && !arrival_played {
        let actions = sim.advance(STEP_S, false)?;
        voice.execute(&mut sim, actions);

        let Some(chunk) = source.read(step)? else {
            break;
        };
        for Utterance {
            heard,
            decided_s,
            speech_s,
            decode_ms,
        } in voice.listen(&chunk)?
        {
            let t0 = Instant::now();
            voice.entries.push(Entry::Heard {
                t_s: decided_s,
                heard: heard.clone(),
                speech_s,
                decode_ms,
            });
            if !heard.rejected()
                && playing.is_some()
                && voice.queue.barge_in(sim.now_s())
                && let Some(p) = playing.take()
            {
                {
                    if let Output::Live(speaker) = &mut output {
                        speaker.stop().context("cannot stop the speaker")?;
                    }
                    voice.entries.push(Entry::Cut {
                        t_s: sim.now_s(),
                        text: p.queued.text,
                        reason: "the wearer spoke",
                    });
                }
            }
            let actions = sim.hear(heard.text.clone(), heard.confidence);
            voice.execute(&mut sim, actions);
            let endpoint_ms = (decided_s - speech_s.1).max(0.0) * 1e3;
            pending_latency = Some((endpoint_ms, decode_ms + t0.elapsed().as_secs_f64() * 1e3));
        }
        let actions = sim.tick();
        voice.execute(&mut sim, actions);
        voice.note_sim(&sim, seen_lines);
        seen_lines = sim.transcript().len();

        // Playback.
        let now = sim.now_s();
        let still = match (&playing, &mut output) {
            (Some(p), Output::Files { .. }) => p.ends_s.is_some_and(|e| now < e),
            (Some(_), Output::Live(speaker)) => speaker.is_speaking(),
            (None, _) => false,
        };
        if !still && let Some(p) = playing.take() {
            arrival_played |= p.arrival;
        }
        let Some(next) = voice.queue.poll(now, playing.is_some()) else {
            if pending_latency.is_some() && playing.is_some() {
                // The reply waits behind a prompt already playing: not a latency sample.
                pending_latency = None;
            }
            continue;
        };
        let queued = match next {
            Playback::Start(q) => q,
            Playback::CutAndStart(q) => {
                if let Some(p) = playing.take() {
                    voice.entries.push(Entry::Cut {
                        t_s: now,
                        text: p.queued.text,
                        reason: "a safety prompt",
                    });
                }
                q
            }
        };
        // Safety: a movement prompt that waited in the queue while the pose went stale
        // is never said (the dialog has asked the wearer to stop meanwhile).
        let prompt = voice.prompts.get(&queued.text).cloned();
        if prompt.as_ref().is_some_and(|p| p.is_movement()) && !sim.pose_fresh() {
            voice.entries.push(Entry::Dropped {
                t_s: now,
                text: queued.text,
                reason: "the pose went stale while it waited",
            });
            continue;
        }
        let t0 = Instant::now();
        let spoken = waymark_voice::numbers::speakable(&queued.text);
        let (file, duration_s) = match &mut output {
            Output::Files { synth, dir } => {
                let pcm = synth
                    .synthesize(&spoken)
                    .with_context(|| format!("cannot synthesise \"{}\"", queued.text))?;
                let name = format!("{:03}.wav", files.len() + 1);
                let path = dir.join(&name);
                audio::wav::write(&path, &pcm)?;
                files.push((path, spoken.clone()));
                (Some(name), Some(pcm.duration_s()))
            }
            Output::Live(speaker) => {
                speaker
                    .speak(&spoken)
                    .with_context(|| format!("cannot say \"{}\"", queued.text))?;
                (None, None)
            }
        };
        let synth_ms = t0.elapsed().as_secs_f64() * 1e3;
        if let Some((endpoint_ms, compute_ms)) = pending_latency.take() {
            latencies.push(Latency {
                endpoint_ms,
                compute_ms: compute_ms + synth_ms,
            });
        }
        voice.entries.push(Entry::Said {
            t_s: now,
            file,
            text: queued.text.clone(),
            spoken,
            duration_s: duration_s.unwrap_or(0.0),
        });
        let mut arrival = false;
        if let Some(prompt) = prompt {
            sim.record_prompt(&prompt);
            sim.obey(&prompt);
            arrival = prompt.is_arrival();
        }
        playing = Some(Playing {
            ends_s: duration_s.map(|d| now + d),
            queued,
            arrival,
        });
    }
    let (outcome, building, graph) = sim.finish();
    demo::save_picture(&dir.join("guide.png"), &outcome, &building, &graph)?;
    let transcript: String = voice.entries.iter().map(|e| format!("{e}\n")).collect();
    crate::plan::write_atomic(&dir.join("transcript.txt"), transcript.as_bytes())?;
    Ok(GuideRun {
        entries: voice.entries,
        prompt_files: files,
        latencies,
        outcome,
    })
}

/// Runs `waymark guide`.
pub fn run(cfg: &Config, args: &GuideArgs) -> anyhow::Result<()> {
    match args.voice {
        VoiceMode::Text => {
            let mut demo_args = args.demo_args();
            demo_args.interactive = true;
            demo::run(cfg, &demo_args)
        }
        VoiceMode::Wav => {
            let Some(input) = &args.input else {
                bail!(
                    "--voice wav needs --input IN.wav (16 kHz mono is best; any PCM WAV is converted)"
                );
            };
            let pcm = audio::wav::read_16k(input)?;
            let recognizer = open_recognizer(cfg)?;
            let synth = cfg
                .voice
                .speaker
                .synthesizer()
                .and_then(|s| s.open())
                .context("cannot start speech synthesis")?;
            let started = Instant::now();
            let mut source = PcmSource::new(pcm)?;
            let output = Output::Files {
                synth,
                dir: args.out.clone(),
            };
            let r = run_loop(cfg, args, &mut source, recognizer, output)?;
            let mut stdout = std::io::stdout().lock();
            for e in &r.entries {
                writeln!(stdout, "{e}")?;
            }
            writeln!(stdout)?;
            let o = &r.outcome;
            if o.arrived {
                writeln!(
                    stdout,
                    "arrived at {} after {:.1} s of conversation and walking ({:.1} s wall); {} prompts in {}",
                    o.destination_id.as_deref().unwrap_or("?"),
                    o.duration_s,
                    started.elapsed().as_secs_f64(),
                    r.prompt_files.len(),
                    args.out.display()
                )?;
            } else {
                writeln!(
                    stdout,
                    "did not arrive within {:.0} s; transcript in {}",
                    o.duration_s,
                    args.out.join("transcript.txt").display()
                )?;
            }
            if let Some(worst) = r
                .latencies
                .iter()
                .map(Latency::total_ms)
                .max_by(f64::total_cmp)
            {
                writeln!(
                    stdout,
                    "reply latency (end of speech → first sample of the reply): worst {worst:.0} ms over {} replies",
                    r.latencies.len()
                )?;
            }
            Ok(())
        }
        VoiceMode::Mic => crate::guide_live::run(cfg, args),
    }
}
