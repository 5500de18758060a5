//! `waymark guide`: the navigation loop with real speech in and out, on any building.
//!
//! The world is simulated (the bundle's walls, the sim localizer unless `[localizer]`
//! says otherwise, a walker that follows the prompts); what is real is the voice:
//!
//! ```text
//! audio ─► Endpointer ─► Recognizer ─► NavigationSession ─► Synthesizer/Speaker ─► sound
//!  (WAV file or mic)    (pocketsphinx/vosk)  (dialog, queue)    (espeak/tts)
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
//! The recognizer's grammar is built from the bundle's destinations (names, aliases,
//! pronunciations). All three modes run the one loop, [`waymark_pipeline::drive`].
//!
//! Latency, as measured here, is from the end of the wearer's speech to the first sample
//! of the reply: the endpointer's hangover (simulated time) plus the computing time of
//! decoding, the dialog and synthesis (wall time, measured).

use std::io::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, bail};
use clap::{Args, ValueEnum};
use waymark_maps::destination::Destination;
use waymark_pipeline::drive::{AudioEars, AudioSource, DriveError, Mouth, Started};
use waymark_pipeline::session::Utterance;
use waymark_voice::asr::Recognizer;
use waymark_voice::audio::{self, Pcm, RATE_HZ};
use waymark_voice::speech::Synthesizer;
use waymark_voice::vad::Endpointer;

use crate::config::Config;
use crate::demo::{self, DemoArgs, Walk};
use crate::site::{SiteArgs, parse_blackout, sim_walk};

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
    /// The building and where the wearer starts.
    #[command(flatten)]
    pub site: SiteArgs,
    /// A stretch of simulated time without markers, `START:END` seconds, or `none`.
    #[arg(long, default_value = "none")]
    pub blackout: String,
    /// Give up after this much simulated time, seconds.
    #[arg(long, default_value_t = 300.0)]
    pub max_time_s: f64,
    /// Seed of the walker's and the localizer's noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Set (by the binary's SIGINT/SIGTERM handler) to end the run: the prompt is cut,
    /// the turret parked, and the command returns normally.
    #[arg(skip)]
    pub stop: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
}

impl Default for GuideArgs {
    fn default() -> Self {
        Self {
            voice: VoiceMode::Wav,
            input: None,
            out: PathBuf::from("guide-out"),
            site: SiteArgs::default(),
            blackout: "none".to_string(),
            max_time_s: 300.0,
            seed: 1,
            stop: None,
        }
    }
}

/// What a run with audio produced.
pub struct GuideRun {
    /// The walk.
    pub walk: Walk,
    /// The prompt files written, with the text each was synthesised from (speakable).
    pub prompt_files: Vec<(PathBuf, String)>,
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

impl AudioSource for PcmSource {
    fn read(
        &mut self,
        n: usize,
    ) -> Result<Option<Vec<i16>>, Box<dyn std::error::Error + Send + Sync>> {
        let from = self.cursor.min(self.pcm.samples.len());
        let to = (self.cursor + n).min(self.pcm.samples.len());
        let mut c = self.pcm.samples[from..to].to_vec();
        c.resize(n, 0);
        self.cursor += n;
        Ok(Some(c))
    }
}

/// Prompts synthesised into numbered WAV files; a prompt plays for its duration on the
/// loop's clock.
pub struct FileMouth {
    synth: Box<dyn Synthesizer>,
    dir: PathBuf,
    ends_s: f64,
    /// The files written, with the words each was synthesised from.
    pub files: Vec<(PathBuf, String)>,
}

impl FileMouth {
    /// Prompts from `synth` into `dir` (which must exist).
    pub fn new(synth: Box<dyn Synthesizer>, dir: PathBuf) -> Self {
        Self {
            synth,
            dir,
            ends_s: f64::NEG_INFINITY,
            files: Vec::new(),
        }
    }
}

impl Mouth for FileMouth {
    fn start(&mut self, now_s: f64, u: &Utterance) -> Result<Started, DriveError> {
        self.synth.adjust(u.voice);
        let pcm = self
            .synth
            .synthesize(&u.spoken)
            .map_err(|e| DriveError::Mouth(Box::new(e)))?;
        let name = format!("{:03}.wav", self.files.len() + 1);
        let path = self.dir.join(&name);
        audio::wav::write(&path, &pcm).map_err(|e| DriveError::Mouth(Box::new(e)))?;
        self.files.push((path, u.spoken.clone()));
        let d = pcm.duration_s();
        self.ends_s = now_s + d;
        Ok(Started {
            file: Some(name),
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

/// The recognizer of `[voice.recognizer]`, restricted to the dialog's grammar for these
/// destinations (the bundle's names, aliases and pronunciations). For PocketSphinx, which
/// refuses a grammar with a word its dictionary lacks, the grammar leaves out what the
/// dictionary cannot say and hears a name by its pronunciation
/// ([`waymark_voice::asr::lexicon::Lexicon::for_grammar`]; `waymark plan` warns about
/// each such name).
pub fn open_recognizer(
    cfg: &Config,
    destinations: &[Destination],
) -> anyhow::Result<Box<dyn Recognizer>> {
    let rc = &cfg.voice.recognizer;
    let sayable = match rc
        .dictionary()
        .map(waymark_voice::asr::lexicon::Lexicon::load)
    {
        Some(Ok(lexicon)) => lexicon.for_grammar(destinations),
        _ => destinations.to_vec(),
    };
    let grammar = waymark_voice::asr::grammar::Grammar::for_dialog(&sayable);
    rc.open(&grammar)
        .context("cannot start the speech recognizer")
}

/// Runs a walk with audio in: `source` through the endpointer and a recognizer built
/// for the building's destinations (`recognizer` given: tests pass one; `None`: the
/// configured one), prompts to `mouth`.
pub fn walk_with_audio(
    cfg: &Config,
    args: &GuideArgs,
    source: Box<dyn AudioSource>,
    recognizer: Option<Box<dyn Recognizer>>,
    mouth: &mut dyn Mouth,
) -> anyhow::Result<Walk> {
    let blackout = parse_blackout(&args.blackout)?;
    let mut w = sim_walk(cfg, &args.site, args.seed, blackout, args.max_time_s)?;
    w.options.stop.clone_from(&args.stop);
    let recognizer = match recognizer {
        Some(r) => r,
        None => open_recognizer(cfg, &w.site.bundle.destinations)?,
    };
    let mut ears = AudioEars::new(
        source,
        Endpointer::new(cfg.voice.vad.clone(), RATE_HZ),
        recognizer,
    );
    w.run(&mut ears, mouth, false, None)
}

/// The scripted mode: `pcm` in, prompt WAVs from `synth` into `args.out` (created here).
pub fn run_wav(
    cfg: &Config,
    args: &GuideArgs,
    pcm: Pcm,
    recognizer: Option<Box<dyn Recognizer>>,
    synth: Box<dyn Synthesizer>,
) -> anyhow::Result<GuideRun> {
    let source = PcmSource::new(pcm)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create output folder {}", args.out.display()))?;
    let mut mouth = FileMouth::new(synth, args.out.clone());
    let walk = walk_with_audio(cfg, args, Box::new(source), recognizer, &mut mouth)?;
    demo::write_walk(&args.out, "guide.png", &walk)?;
    Ok(GuideRun {
        walk,
        prompt_files: mouth.files,
    })
}

/// Runs `waymark guide`.
pub fn run(cfg: &Config, args: &GuideArgs) -> anyhow::Result<()> {
    match args.voice {
        VoiceMode::Text => {
            let demo_args = DemoArgs {
                interactive: true,
                say: Vec::new(),
                blackout: args.blackout.clone(),
                site: args.site.clone(),
                out: args.out.clone(),
                max_time_s: args.max_time_s,
                seed: args.seed,
            };
            demo::run(cfg, &demo_args)
        }
        VoiceMode::Wav => {
            let Some(input) = &args.input else {
                bail!(
                    "--voice wav needs --input IN.wav (16 kHz mono is best; any PCM WAV is converted)"
                );
            };
            let pcm = audio::wav::read_16k(input)?;
            // Check the building and the recognizer before anything is written.
            let site = args.site.load(cfg)?;
            let recognizer = open_recognizer(cfg, &site.bundle.destinations)?;
            let synth = cfg
                .voice
                .speaker
                .synthesizer()
                .and_then(|s| s.open())
                .context("cannot start speech synthesis")?;
            let started = Instant::now();
            let r = run_wav(cfg, args, pcm, Some(recognizer), synth)?;
            let mut stdout = std::io::stdout().lock();
            writeln!(
                stdout,
                "localizer: {}; recognizer: {}; speaker: {}",
                r.walk.localizer,
                cfg.voice.recognizer.backend(),
                cfg.voice.speaker.backend()
            )?;
            for e in &r.walk.journey.entries {
                writeln!(stdout, "{e}")?;
            }
            writeln!(stdout)?;
            let j = &r.walk.journey;
            writeln!(stdout, "{}", demo::counts_line(j))?;
            if j.interrupted {
                writeln!(
                    stdout,
                    "interrupted after {:.1} s: the prompt was cut and the turret parked",
                    j.duration_s
                )?;
            } else if j.arrived {
                writeln!(
                    stdout,
                    "arrived at {} after {:.1} s of conversation and walking ({:.1} s wall); {} prompts in {}",
                    j.destination_id.as_deref().unwrap_or("?"),
                    j.duration_s,
                    started.elapsed().as_secs_f64(),
                    r.prompt_files.len(),
                    args.out.display()
                )?;
            } else {
                writeln!(
                    stdout,
                    "did not arrive within {:.0} s; transcript in {}",
                    j.duration_s,
                    args.out.join("transcript.txt").display()
                )?;
            }
            writeln!(
                stdout,
                "{}",
                waymark_pipeline::metrics::GuidanceMetrics::of(j)
            )?;
            if let Some(worst) = j
                .latencies
                .iter()
                .map(|l| l.total_ms())
                .max_by(f64::total_cmp)
            {
                writeln!(
                    stdout,
                    "reply latency (end of speech → first sample of the reply): worst {worst:.0} ms over {} replies",
                    j.latencies.len()
                )?;
            }
            Ok(())
        }
        VoiceMode::Mic => crate::guide_live::run(cfg, args),
    }
}
