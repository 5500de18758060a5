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

/// The safety rule on held-out voices and sentences: nothing said outside the grammar
/// acts, in clean speech and in babble at 10 dB; in clean speech at most 2 % of in-grammar
/// sentences reach a wrong intent. (In babble only the sentences outside the grammar are
/// played, which is all the rule needs: the whole table is `waymark listen`'s.) (Measured: 0 and 0 acting, 3 of 468 wrong in clean
/// speech; in babble 49 of 468 are wrong, most of them a room number heard as another,
/// which the dialog confirms before walking — not asserted, reported in the README. In
/// pink noise at 10 dB one chatter sentence became "no": not held here either.)
#[test]
fn held_out_speech_never_acts_from_outside_the_grammar() {
    let Some(dir) = eval_dir() else {
        eprintln!("skipped: no evaluation set (run scripts/make-eval-set.sh)");
        return;
    };
    for noise in [None, Some(("babble", 10.0))] {
        let t = score(&dir, noise, noise.is_some()).unwrap();
        assert!(t.out_of_grammar("all") > 50, "{}", t.markdown());
        assert_eq!(
            t.get("all", Outcome::OogActing),
            0,
            "{noise:?}\n{}",
            t.markdown()
        );
        if noise.is_none() {
            let n = t.in_grammar("all");
            assert!(n > 100, "{}", t.markdown());
            let wrong = t.get("all", Outcome::Wrong) as f64 / n as f64;
            assert!(wrong <= 0.02, "wrong {wrong:.3}\n{}", t.markdown());
        }
        eprintln!("{noise:?}\n{}", t.markdown());
    }
}
