//! `waymark listen`: what the recognizer hears in recordings and what the dialog would
//! make of it — for bringing up a rig's microphone and for scoring the recognizer.
//!
//! Each file goes through the endpointer and the configured recognizer (its grammar
//! built from the building's destinations, as in `guide`), and each utterance through
//! [`waymark_voice::dialog::Dialog::interpret`]. One recognizer hears all the files in
//! turn, as in one conversation (PocketSphinx adapts its cepstral mean from utterance to
//! utterance).
//!
//! With `--manifest FILE` (as `scripts/make-eval-set.sh` writes) the files and what was
//! really said come from the manifest, and a table scores them: in-grammar sentences
//! reaching the right intent, asked about ("Did you say …?"), refused, or reaching a
//! wrong one; out-of-grammar sentences refused, accepted harmlessly (a question, a
//! request that is then confirmed) or accepted as an acting command. `--noise BED.wav
//! --snr DB` plays each sentence in noise, with the noise running before and after it.

use std::collections::BTreeMap;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use clap::Args;
use serde_json::json;
use waymark_pipeline::listen::{self, Utterance};
use waymark_voice::audio::mix::{self, Mix};
use waymark_voice::audio::{self, RATE_HZ};
use waymark_voice::dialog::{Decision, Dialog};
use waymark_voice::intent::{Intent, Stakes};

use crate::config::Config;
use crate::site::SiteArgs;

/// Arguments of `waymark listen`.
#[derive(Args, Debug, Clone, Default)]
pub struct ListenArgs {
    /// Recordings (WAV, any PCM format; converted to 16 kHz mono).
    #[arg(value_name = "IN.wav")]
    pub files: Vec<PathBuf>,
    /// A prepared bundle whose destinations make the grammar (default: the demo building).
    #[arg(long, value_name = "FILE", conflicts_with = "map")]
    pub bundle: Option<PathBuf>,
    /// A bundle by name from the configured map store.
    #[arg(long, value_name = "NAME")]
    pub map: Option<String>,
    /// One JSON object per line and file.
    #[arg(long)]
    pub json: bool,
    /// A manifest (tab-separated: file, split, family, voice, speed, in_grammar, text) of
    /// recordings to score; file paths are relative to it.
    #[arg(long, value_name = "FILE")]
    pub manifest: Option<PathBuf>,
    /// With --manifest: only this split (`tune`, `heldout`).
    #[arg(long, value_name = "SPLIT")]
    pub split: Option<String>,
    /// A noise recording to play under each file (looped).
    #[arg(long, value_name = "BED.wav")]
    pub noise: Option<PathBuf>,
    /// Signal-to-noise ratio of the speech over the noise, dB (needs --noise).
    #[arg(
        long,
        value_name = "DB",
        requires = "noise",
        allow_hyphen_values = true
    )]
    pub snr: Option<f64>,
    /// Noise (or silence) before each recording, seconds (default 1 with --noise, else 0).
    #[arg(long, value_name = "S")]
    pub lead_s: Option<f64>,
    /// Noise (or silence) after each recording, seconds (default 1.5 with --noise, else 0).
    #[arg(long, value_name = "S")]
    pub tail_s: Option<f64>,
    /// With --manifest: score whole conversations instead of single recordings — each
    /// voice asks for each destination it has a recording of and confirms with its own
    /// "yes", up to three attempts per turn, and the simulated walk must arrive.
    #[arg(long, requires = "manifest")]
    pub conversations: bool,
}

impl ListenArgs {
    /// The building whose destinations make the grammar.
    pub fn site(&self) -> SiteArgs {
        SiteArgs {
            bundle: self.bundle.clone(),
            map: self.map.clone(),
            from: None,
        }
    }
}

/// One recording to hear, and what was said in it when known.
#[derive(Clone, Debug, PartialEq)]
pub struct Item {
    /// The file.
    pub path: PathBuf,
    /// What was said, and whether it is in the grammar (from a manifest).
    pub truth: Option<Truth>,
    /// `family/speed` for the table (from a manifest).
    pub group: String,
    /// Who said it: `family voice` (from a manifest; empty otherwise).
    pub voice: String,
    /// How fast: `slow`, `normal`, `fast` (from a manifest; empty otherwise).
    pub speed: String,
}

/// What was said in a recording.
#[derive(Clone, Debug, PartialEq)]
pub struct Truth {
    /// The words.
    pub text: String,
    /// True when the sentence is one the dialog understands.
    pub in_grammar: bool,
}

/// Reads a manifest; `split` keeps only that split.
pub fn read_manifest(path: &Path, split: Option<&str>) -> anyhow::Result<Vec<Item>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read the manifest {}", path.display()))?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut items = Vec::new();
    for (n, line) in text.lines().enumerate().skip(1) {
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split('\t').collect();
        let [file, s, family, voice, speed, in_grammar, text] = f[..] else {
            bail!(
                "{}:{}: expected 7 tab-separated fields (file, split, family, voice, speed, in_grammar, text), got {}",
                path.display(),
                n + 1,
                f.len()
            );
        };
        let in_grammar = match in_grammar {
            "true" => true,
            "false" => false,
            other => bail!(
                "{}:{}: in_grammar must be true or false, not {other:?}",
                path.display(),
                n + 1
            ),
        };
        if split.is_some_and(|want| want != s) {
            continue;
        }
        items.push(Item {
            path: dir.join(file),
            truth: Some(Truth {
                text: text.to_owned(),
                in_grammar,
            }),
            group: format!("{family} {speed}"),
            voice: format!("{family} {voice}"),
            speed: speed.to_owned(),
        });
    }
    if items.is_empty() {
        bail!(
            "{} lists no recordings{}",
            path.display(),
            split
                .map(|s| format!(" in split {s:?}"))
                .unwrap_or_default()
        );
    }
    Ok(items)
}

/// What became of one recording, scored against the truth when there is one.
#[derive(Clone, Debug)]
pub struct Scored {
    /// The recording.
    pub item: Item,
    /// Every utterance found in it.
    pub utterances: Vec<Utterance>,
    /// Its length, seconds (with the noise around it).
    pub duration_s: f64,
    /// Wall time to hear it (endpointing, decoding), seconds.
    pub wall_s: f64,
    /// The outcome, when the truth is known.
    pub outcome: Option<Outcome>,
}

/// How a recording was handled, against what was said.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Outcome {
    /// In the grammar, acted on as said.
    Right,
    /// In the grammar, asked about with the right intent ("Did you say …?").
    AskedRight,
    /// In the grammar, nothing acted on.
    Rejected,
    /// In the grammar, another intent acted on or asked about.
    Wrong,
    /// Outside the grammar, nothing acted on.
    OogRejected,
    /// Outside the grammar, a question or a request (confirmed before anything happens).
    OogHarmless,
    /// Outside the grammar, acted on as yes, no, a choice, cancel or resume.
    OogActing,
    /// Outside the grammar, acted on as stop or pause only
    /// ([`Intent::only_halts`]): the wearer stands still until "resume guidance" (an
    /// acting accept too, in the table's "acting" column).
    OogHalt,
}

/// The utterance of a file that counts: the first acted on, else the first asked about,
/// else the last.
pub fn decisive(utterances: &[Utterance]) -> Option<&Utterance> {
    utterances
        .iter()
        .find(|u| u.interpretation.decision == Decision::Act)
        .or_else(|| {
            utterances
                .iter()
                .find(|u| u.interpretation.decision == Decision::Ask)
        })
        .or(utterances.last())
}

/// True when two readings mean the same thing (a request: the same destination, or the
/// same category).
fn same(a: &Intent, a_dest: Option<&str>, b: &Intent, b_dest: Option<&str>) -> bool {
    match (a, b) {
        (Intent::GoTo { .. }, Intent::GoTo { .. }) => a_dest.is_some() && a_dest == b_dest,
        _ => a == b,
    }
}

/// Scores the utterances of a recording against what was said.
pub fn outcome(dialog: &Dialog, truth: &Truth, utterances: &[Utterance]) -> Outcome {
    let meant = dialog.interpret(&truth.text, 1.0);
    let acted: Vec<&Utterance> = utterances.iter().filter(|u| u.intent().is_some()).collect();
    if truth.in_grammar {
        let is_meant = |u: &&Utterance| {
            same(
                &u.interpretation.intent,
                u.interpretation.destination.as_deref(),
                &meant.intent,
                meant.destination.as_deref(),
            )
        };
        if acted.iter().any(|u| !is_meant(u)) {
            return Outcome::Wrong;
        }
        if acted.iter().any(|u| u.accepted()) {
            Outcome::Right
        } else if acted.is_empty() {
            Outcome::Rejected
        } else {
            Outcome::AskedRight
        }
    } else {
        let acting: Vec<&Intent> = acted
            .iter()
            .filter(|u| u.accepted() && u.interpretation.intent.stakes() == Stakes::Acting)
            .map(|u| &u.interpretation.intent)
            .collect();
        if acting.iter().any(|i| !i.only_halts()) {
            Outcome::OogActing
        } else if !acting.is_empty() {
            Outcome::OogHalt
        } else if acted.is_empty() {
            Outcome::OogRejected
        } else {
            Outcome::OogHarmless
        }
    }
}

/// A stable place in the noise bed for a file, so that every run mixes alike.
fn offset_for(path: &Path, len: usize) -> usize {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in path
        .file_name()
        .map(|n| n.as_encoded_bytes())
        .unwrap_or(b"")
    {
        h = (h ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3);
    }
    (h % len.max(1) as u64) as usize
}

/// Plays recordings as `listen` hears them: in the noise bed at the SNR when given, with
/// noise (or silence) before and after.
pub struct Player {
    noise: Option<Vec<i16>>,
    snr_db: Option<f64>,
    lead: usize,
    tail: usize,
}

impl Player {
    /// The player of these arguments (it reads the noise bed).
    pub fn new(args: &ListenArgs) -> anyhow::Result<Self> {
        let noise = match &args.noise {
            Some(path) => Some(audio::wav::read_16k(path)?.samples),
            None => None,
        };
        let with_noise = noise.is_some();
        let samples = |s: Option<f64>, default: f64| {
            (s.unwrap_or(if with_noise { default } else { 0.0 }).max(0.0) * f64::from(RATE_HZ))
                as usize
        };
        Ok(Self {
            snr_db: args.snr.filter(|_| with_noise),
            lead: samples(args.lead_s, 1.0),
            tail: samples(args.tail_s, 1.5),
            noise,
        })
    }

    /// A recording as played (16 kHz mono).
    pub fn pcm(&self, path: &Path) -> anyhow::Result<Vec<i16>> {
        let speech = audio::wav::read_16k(path)?.samples;
        let noise = self.noise.as_deref().unwrap_or(&[]);
        Ok(mix::in_noise(
            &speech,
            noise,
            Mix {
                snr_db: self.snr_db,
                lead: self.lead,
                tail: self.tail,
                offset: offset_for(path, noise.len()),
            },
        ))
    }
}

/// Hears every item (mixed into `noise` at `snr_db` when given) and scores it.
pub fn hear_all(
    cfg: &Config,
    args: &ListenArgs,
    items: &[Item],
    mut each: impl FnMut(&Scored, &Dialog) -> anyhow::Result<()>,
) -> anyhow::Result<Vec<Scored>> {
    let site = args.site().load(cfg)?;
    let destinations = site.bundle.destinations.clone();
    let mut recognizer = crate::guide::open_recognizer(cfg, &destinations)?;
    let dialog = Dialog::new(destinations, cfg.dialog.clone());
    let player = Player::new(args)?;
    let mut all = Vec::with_capacity(items.len());
    for item in items {
        let pcm = player.pcm(&item.path)?;
        let t0 = Instant::now();
        let utterances = listen::listen(&pcm, &cfg.voice.vad, recognizer.as_mut(), &dialog)
            .with_context(|| format!("the recognizer failed on {}", item.path.display()))?;
        let wall_s = t0.elapsed().as_secs_f64();
        let outcome = item
            .truth
            .as_ref()
            .map(|t| outcome(&dialog, t, &utterances));
        let scored = Scored {
            item: item.clone(),
            utterances,
            duration_s: pcm.len() as f64 / f64::from(RATE_HZ),
            wall_s,
            outcome,
        };
        each(&scored, &dialog)?;
        all.push(scored);
    }
    Ok(all)
}

/// The JSON line of a recording.
pub fn json_line(s: &Scored, dialog: &Dialog) -> serde_json::Value {
    let u = decisive(&s.utterances);
    let (reason, accepted) = match u.map(|u| u.interpretation.decision) {
        None => ("no speech found".to_owned(), false),
        Some(Decision::Act) => ("accepted".to_owned(), true),
        Some(Decision::Ask) => ("asked: below the accept threshold".to_owned(), false),
        Some(Decision::Reject(r)) => (r.words().to_owned(), false),
    };
    let mut m = serde_json::Map::new();
    let mut put = |k: &str, v: serde_json::Value| {
        m.insert(k.to_owned(), v);
    };
    put("file", json!(s.item.path.display().to_string()));
    put("heard", json!(u.map_or("", |u| u.heard.as_str())));
    put(
        "confidence",
        json!(u.map_or(0.0, |u| f64::from(u.confidence))),
    );
    put("accepted", json!(accepted));
    put("reason", json!(reason));
    put(
        "intent",
        json!(u.and_then(|u| u.intent()).map(|i| i.name())),
    );
    put("utterances", json!(s.utterances.len()));
    put("speech_s", json!(u.map(|u| [u.speech_s.0, u.speech_s.1])));
    put("decode_ms", json!(u.map(|u| u.decode_ms)));
    put("rtf", json!(s.wall_s / s.duration_s.max(1e-9)));
    if let Some(u) = u.filter(|u| u.intent().is_some()) {
        if let Some(d) = &u.interpretation.destination {
            put("destination", json!(d));
        }
        match &u.interpretation.intent {
            Intent::Nearest { category } => {
                put("category", json!(format!("{category:?}").to_lowercase()));
            }
            Intent::Choose { index } => put("choice", json!(index)),
            _ => {}
        }
    }
    // Every utterance with what its words mean whatever the decision (for tuning).
    let all: Vec<serde_json::Value> = s
        .utterances
        .iter()
        .map(|u| {
            json!({
                "heard": u.heard,
                "confidence": u.confidence,
                "means": u.interpretation.intent.name(),
                "destination": u.interpretation.destination,
                "stakes": format!("{:?}", u.interpretation.intent.stakes()).to_lowercase(),
                "key": meaning_key(&u.interpretation),
            })
        })
        .collect();
    put("all", json!(all));
    if let (Some(t), Some(o)) = (&s.item.truth, s.outcome) {
        put("said", json!(t.text));
        put(
            "said_key",
            json!(meaning_key(&dialog.interpret(&t.text, 1.0))),
        );
        put("in_grammar", json!(t.in_grammar));
        put("outcome", json!(format!("{o:?}")));
    }
    serde_json::Value::Object(m)
}

/// A string that is equal for two readings that mean the same thing (for tuning).
fn meaning_key(i: &waymark_voice::dialog::Interpretation) -> String {
    match (&i.intent, &i.destination) {
        (Intent::GoTo { .. }, Some(d)) => format!("navigate {d}"),
        (Intent::GoTo { target }, None) => format!("navigate ?{target}"),
        (other, _) => format!("{other:?}"),
    }
}

/// Counts of outcomes, by group and in total.
#[derive(Clone, Debug, Default)]
pub struct Table {
    /// Group → outcome → count.
    pub rows: BTreeMap<String, BTreeMap<Outcome, usize>>,
}

impl Table {
    /// The table of these results.
    pub fn of(results: &[Scored]) -> Self {
        let mut rows: BTreeMap<String, BTreeMap<Outcome, usize>> = BTreeMap::new();
        for s in results {
            if let Some(o) = s.outcome {
                for g in [s.item.group.clone(), "all".to_owned()] {
                    *rows.entry(g).or_default().entry(o).or_default() += 1;
                }
            }
        }
        Self { rows }
    }

    /// The count of an outcome in a group.
    pub fn get(&self, group: &str, o: Outcome) -> usize {
        self.rows
            .get(group)
            .and_then(|r| r.get(&o))
            .copied()
            .unwrap_or(0)
    }

    /// In-grammar recordings of a group.
    pub fn in_grammar(&self, group: &str) -> usize {
        use Outcome::*;
        [Right, AskedRight, Rejected, Wrong]
            .iter()
            .map(|&o| self.get(group, o))
            .sum()
    }

    /// Out-of-grammar recordings of a group.
    pub fn out_of_grammar(&self, group: &str) -> usize {
        use Outcome::*;
        [OogRejected, OogHarmless, OogActing, OogHalt]
            .iter()
            .map(|&o| self.get(group, o))
            .sum()
    }

    /// The Markdown table.
    pub fn markdown(&self) -> String {
        use Outcome::*;
        let mut s = String::from(
            "| group | in grammar | right | asked (right) | rejected | wrong | out of grammar | rejected | harmless | acting | of which stop/pause only |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
        );
        let mut groups: Vec<&String> = self.rows.keys().filter(|g| *g != "all").collect();
        let all = "all".to_owned();
        groups.push(&all);
        for g in groups {
            if !self.rows.contains_key(g) {
                continue;
            }
            let n = self.in_grammar(g);
            let pct = |k: usize| {
                if n == 0 {
                    "–".to_owned()
                } else {
                    format!("{k} ({:.0} %)", 100.0 * k as f64 / n as f64)
                }
            };
            s.push_str(&format!(
                "| {g} | {n} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                pct(self.get(g, Right)),
                self.get(g, AskedRight),
                self.get(g, Rejected),
                pct(self.get(g, Wrong)),
                self.out_of_grammar(g),
                self.get(g, OogRejected),
                self.get(g, OogHarmless),
                self.get(g, OogActing) + self.get(g, OogHalt),
                self.get(g, OogHalt),
            ));
        }
        s
    }
}

/// Runs `waymark listen`.
pub fn run(cfg: &Config, args: &ListenArgs) -> anyhow::Result<()> {
    let mut items: Vec<Item> = args
        .files
        .iter()
        .map(|p| Item {
            path: p.clone(),
            truth: None,
            group: String::new(),
            voice: String::new(),
            speed: String::new(),
        })
        .collect();
    if let Some(m) = &args.manifest {
        items.extend(read_manifest(m, args.split.as_deref())?);
    }
    if items.is_empty() {
        bail!("give recordings to listen to (IN.wav …) or --manifest FILE");
    }
    if args.conversations {
        let runs = crate::conversations::run_all(cfg, args, &items)?;
        let mut stdout = std::io::stdout().lock();
        writeln!(stdout, "{}", crate::conversations::markdown(&runs))?;
        return Ok(());
    }
    let mut stdout = std::io::stdout().lock();
    let results = hear_all(cfg, args, &items, |s, dialog| {
        if args.json {
            writeln!(stdout, "{}", json_line(s, dialog))?;
        } else {
            write_plain(&mut stdout, s)?;
        }
        Ok(())
    })?;
    let table = Table::of(&results);
    if !table.rows.is_empty() {
        let out = &mut std::io::stderr().lock();
        writeln!(out, "\n{}", table.markdown())?;
        let audio_s: f64 = results.iter().map(|s| s.duration_s).sum();
        let wall_s: f64 = results.iter().map(|s| s.wall_s).sum();
        let mut ends: Vec<f64> = results
            .iter()
            .flat_map(|s| s.utterances.iter().map(|u| u.decode_ms))
            .collect();
        ends.sort_by(f64::total_cmp);
        let p = |q: f64| {
            ends.get(((ends.len() as f64 - 1.0) * q).round() as usize)
                .copied()
        };
        writeln!(
            out,
            "real-time factor {:.3} ({wall_s:.1} s for {audio_s:.1} s of audio); final decoding step median {:.1} ms, 95th percentile {:.1} ms",
            wall_s / audio_s.max(1e-9),
            p(0.5).unwrap_or(0.0),
            p(0.95).unwrap_or(0.0),
        )?;
    }
    Ok(())
}

fn write_plain(out: &mut impl std::io::Write, s: &Scored) -> anyhow::Result<()> {
    write!(out, "{}:", s.item.path.display())?;
    if s.utterances.is_empty() {
        writeln!(out, " no speech found")?;
    }
    for u in &s.utterances {
        let what = match u.interpretation.decision {
            Decision::Act => format!("accepted: {}", describe(u)),
            Decision::Ask => format!("asked about: {}", describe(u)),
            Decision::Reject(r) => format!("rejected ({})", r.words()),
        };
        writeln!(
            out,
            " [{:.2}–{:.2} s] heard {:?} (confidence {:.2}) → {what}",
            u.speech_s.0, u.speech_s.1, u.heard, u.confidence
        )?;
    }
    if let (Some(t), Some(o)) = (&s.item.truth, s.outcome) {
        writeln!(out, "    said {:?}: {o:?}", t.text)?;
    }
    Ok(())
}

fn describe(u: &Utterance) -> String {
    let i = &u.interpretation;
    match (&i.intent, &i.destination) {
        (_, Some(d)) => format!("{} {d}", i.intent.name()),
        (Intent::Nearest { category }, None) => {
            format!("nearest {}", format!("{category:?}").to_lowercase())
        }
        (Intent::Choose { index }, None) => format!("choose {index}"),
        (intent, None) => intent.name().to_owned(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bad_manifest_line_is_named() {
        let dir = std::env::temp_dir().join(format!("waymark-listen-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let m = dir.join("manifest.tsv");
        std::fs::write(&m, "header\na.wav\ttune\tx\tv\tslow\tmaybe\tyes\n").unwrap();
        let e = read_manifest(&m, None).unwrap_err().to_string();
        assert!(e.contains(":2: in_grammar must be true or false"), "{e}");
        std::fs::write(&m, "header\na.wav\ttune\n").unwrap();
        let e = read_manifest(&m, None).unwrap_err().to_string();
        assert!(e.contains("expected 7 tab-separated fields"), "{e}");
        std::fs::write(&m, "header\na.wav\ttune\tx\tv\tslow\ttrue\tyes\n").unwrap();
        let items = read_manifest(&m, Some("tune")).unwrap();
        assert_eq!(items[0].path, dir.join("a.wav"));
        assert!(read_manifest(&m, Some("heldout")).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
