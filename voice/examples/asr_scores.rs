//! Prints the PocketSphinx rejection score of every voice fixture (for tuning).
//!
//! Run: `cargo run --release -p waymark-voice --features pocketsphinx --example asr_scores`
use std::path::Path;

#[path = "../tests/asr_common/mod.rs"]
mod asr_common;

use waymark_voice::asr::grammar::Grammar;
use waymark_voice::asr::pocketsphinx::PocketSphinx;
use waymark_voice::asr::{PocketSphinxConfig, Recognizer};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/wav");
    let grammar = Grammar::for_dialog(&asr_common::demo_destinations());
    let mut rec = PocketSphinx::new(&PocketSphinxConfig::default(), &grammar)?;
    let manifest = std::fs::read_to_string(dir.join("manifest.tsv"))?;
    for line in manifest.lines().skip(1) {
        let cols: Vec<&str> = line.split('\t').collect();
        let pcm = waymark_voice::audio::wav::read_16k(&dir.join(cols[0]))?;
        let heard = rec.recognize(&pcm.samples)?;
        let s = rec.last_scores();
        println!(
            "{:>7.2}\t{}\t{}\t{:?}\t{:?}",
            s.llr_per_frame,
            cols[cols.len() - 1],
            cols[0],
            cols[4],
            heard.text
        );
    }
    Ok(())
}
