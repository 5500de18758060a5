//! Speech in noise (`waymark listen`'s scoring): every new voice command from a WAV, and
//! the held-out evaluation set's safety rule — no sentence outside the grammar becomes
//! an acting command (yes, no, a choice, cancel, stop, pause, resume) — in clean speech and
//! in babble at 10 dB. The evaluation set is made by `scripts/make-eval-set.sh` (which
//! `scripts/test.sh` runs) into `$WAYMARK_EVAL_DIR`, default `~/.cache/waymark-eval/v1`.

use std::path::{Path, PathBuf};

use waymark::config::Config;
use waymark::listen_cmd::{self, ListenArgs, Outcome, Table};
use waymark_backends::sim::building::demo_building;
use waymark_pipeline::listen;
use waymark_voice::asr::RecognizerConfig;
use waymark_voice::asr::grammar::Grammar;
use waymark_voice::audio;
use waymark_voice::dialog::{Dialog, DialogConfig};

fn eval_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("WAYMARK_EVAL_DIR")
        .map(PathBuf::from)
        .or_else(|| {
            std::env::var_os("HOME").map(|h| Path::new(&h).join(".cache/waymark-eval/v1"))
        })?;
    if dir.join("manifest.tsv").is_file() {
        Some(dir)
    } else if std::env::var_os("WAYMARK_EVAL_DIR").is_some() {
        panic!(
            "WAYMARK_EVAL_DIR={} has no manifest.tsv; run scripts/make-eval-set.sh",
            dir.display()
        );
    } else {
        None
    }
}

/// Each new command, said by espeak-ng (en-us, 150 words per minute), is heard as its
/// words through the endpointer and PocketSphinx with the demo building's grammar, and
/// those words are the command's intent. Whether it is acted on at once, asked about or
/// refused is the confidence's business, scored in the held-out table.
#[test]
fn every_new_command_is_heard_from_a_wav() {
    let destinations = demo_building().destinations;
    let grammar = Grammar::for_dialog(&destinations);
    let mut r = RecognizerConfig::default().open(&grammar).unwrap();
    let dialog = Dialog::new(destinations, DialogConfig::default());
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/wav/commands");
    for (words, intent) in [
        ("speak faster", "faster"),
        ("speak slower", "slower"),
        ("louder", "louder"),
        ("quieter", "quieter"),
        ("more detail", "more_detail"),
        ("less detail", "less_detail"),
        ("what is around me", "around_me"),
        ("pause guidance", "pause"),
        ("resume guidance", "resume"),
    ] {
        let path = dir.join(format!("en-us-150-{}.wav", words.replace(' ', "-")));
        let pcm = audio::wav::read_16k(&path).unwrap().samples;
        let got = listen::listen(&pcm, &Config::default().voice.vad, r.as_mut(), &dialog).unwrap();
        assert_eq!(got.len(), 1, "{words}: {got:?}");
        assert_eq!(got[0].heard, words);
        assert_eq!(dialog.interpret(&got[0].heard, 1.0).intent.name(), intent);
    }
}

/// Scores the held-out split, or only its sentences outside the grammar (`oog_only`).
fn score(dir: &Path, noise: Option<(&str, f64)>, oog_only: bool) -> anyhow::Result<Table> {
    let cfg = Config::default();
    let args = ListenArgs {
        noise: noise.map(|(n, _)| dir.join("noise").join(format!("{n}.wav"))),
        snr: noise.map(|(_, s)| s),
        ..ListenArgs::default()
    };
    let mut items = listen_cmd::read_manifest(&dir.join("manifest.tsv"), Some("heldout"))?;
    if oog_only {
        items.retain(|i| i.truth.as_ref().is_some_and(|t| !t.in_grammar));
    }
    let results = listen_cmd::hear_all(&cfg, &args, &items, |_, _| Ok(()))?;
    Ok(Table::of(&results))
}

/// The safety rule on held-out voices and sentences, clean and in babble at 10 dB: nothing
/// said outside the grammar confirms, refuses, chooses, cancels or resumes; at most 1 %
/// of it becomes "stop" or "pause guidance", which only make the wearer stand still until
/// "resume guidance"; in clean speech at most 2 % of in-grammar sentences reach a wrong
/// intent. (In babble only the sentences outside the grammar are played, which is all
/// the rule needs: the whole table is `waymark listen`'s, in the README.)
#[test]
fn held_out_speech_outside_the_grammar_never_moves_the_wearer_clean() {
    held_out_rule(None).unwrap();
}

/// As above, in babble at 10 dB (a test of its own, so that the two run side by side).
#[test]
fn held_out_speech_outside_the_grammar_never_moves_the_wearer_in_babble() {
    held_out_rule(Some(("babble", 10.0))).unwrap();
}

fn held_out_rule(noise: Option<(&str, f64)>) -> anyhow::Result<()> {
    let Some(dir) = eval_dir() else {
        eprintln!("skipped: no evaluation set (run scripts/make-eval-set.sh)");
        return Ok(());
    };
    let t = score(&dir, noise, noise.is_some())?;
    assert!(t.out_of_grammar("all") > 50, "{}", t.markdown());
    assert_eq!(
        t.get("all", Outcome::OogActing),
        0,
        "{noise:?}\n{}",
        t.markdown()
    );
    let halts = t.get("all", Outcome::OogHalt);
    assert!(
        halts as f64 <= 0.01 * t.out_of_grammar("all") as f64,
        "{halts} stop/pause from outside the grammar, {noise:?}\n{}",
        t.markdown()
    );
    if noise.is_none() {
        let n = t.in_grammar("all");
        assert!(n > 100, "{}", t.markdown());
        let wrong = t.get("all", Outcome::Wrong) as f64 / n as f64;
        assert!(wrong <= 0.02, "wrong {wrong:.3}\n{}", t.markdown());
    }
    eprintln!("{noise:?}\n{}", t.markdown());
    Ok(())
}

/// A conversation scored from recordings (`waymark listen --conversations`): a voice that
/// asks for room 104 and says "yes" is guided there, and the simulated walk arrives; a
/// voice whose only "yes" is silence is counted as not confirmed, not as arrived.
#[test]
fn a_conversation_from_recordings_arrives_and_a_missing_yes_is_not_counted_as_one() {
    use waymark::conversations::{self, Ending};
    let tmp = tempfile::tempdir().unwrap();
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/wav");
    let silence = tmp.path().join("silence.wav");
    audio::wav::write(&silence, &audio::Pcm::new(vec![0i16; 16_000], 16_000)).unwrap();
    let f = |name: &str| fixtures.join(name).display().to_string();
    let mut manifest = String::from("file\tsplit\tfamily\tvoice\tspeed\tin_grammar\ttext\n");
    for (file, voice, speed, text) in [
        (
            f("en-us-130-take-me-to-room-one-oh-four-clean.wav"),
            "a",
            "normal",
            "take me to room one oh four",
        ),
        (
            f("en-us-190-take-me-to-room-one-oh-four-clean.wav"),
            "a",
            "fast",
            "take me to room one oh four",
        ),
        (f("en-us-130-yes-clean.wav"), "a", "normal", "yes"),
        (f("en-us-190-yes-clean.wav"), "a", "fast", "yes"),
        (
            f("en-us-130-take-me-to-room-one-oh-four-clean.wav"),
            "b",
            "normal",
            "take me to room one oh four",
        ),
        (silence.display().to_string(), "b", "normal", "yes"),
    ] {
        manifest.push_str(&format!(
            "{file}\tt\tespeak-ng\t{voice}\t{speed}\ttrue\t{text}\n"
        ));
    }
    let path = tmp.path().join("manifest.tsv");
    std::fs::write(&path, manifest).unwrap();
    let items = listen_cmd::read_manifest(&path, None).unwrap();
    let args = ListenArgs {
        manifest: Some(path),
        conversations: true,
        ..ListenArgs::default()
    };
    let runs = conversations::run_all(&Config::default(), &args, &items).unwrap();
    let ending = |voice: &str| {
        runs.iter()
            .find(|r| r.voice == format!("espeak-ng {voice}"))
            .map(|r| r.ending)
    };
    assert_eq!(ending("a"), Some(Ending::Arrived), "{runs:?}");
    assert_eq!(ending("b"), Some(Ending::ConfirmFailed), "{runs:?}");
    let table = conversations::markdown(&runs);
    assert!(table.contains("| all | 2 | 1 (50 %) |"), "{table}");
}
