//! Shared by the recognizer tests and the bench: the fixture manifest and a grammar of
//! the simulated building's destinations.
#![allow(dead_code, clippy::unwrap_used)]

use std::path::PathBuf;

use nalgebra::Point2;
use waymark_maps::destination::{Category, Destination};

/// `tests/fixtures/wav` of the workspace.
pub fn fixtures_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/wav")
}

/// One row of `manifest.tsv`.
#[derive(Clone, Debug)]
pub struct Fixture {
    pub file: PathBuf,
    pub voice: String,
    pub speed: String,
    pub noise: String,
    pub text: String,
    pub in_grammar: bool,
}

/// The rows of `manifest.tsv`.
pub fn manifest() -> Vec<Fixture> {
    let dir = fixtures_dir();
    let text = std::fs::read_to_string(dir.join("manifest.tsv")).unwrap();
    text.lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split('\t').collect();
            Fixture {
                file: dir.join(f[0]),
                voice: f[1].into(),
                speed: f[2].into(),
                noise: f[3].into(),
                text: f[4].into(),
                in_grammar: f[5] == "true",
            }
        })
        .collect()
}

/// The destinations of `waymark_backends::sim::demo_building()` (names, aliases,
/// categories), rebuilt here because `waymark-voice` cannot depend on the backends.
pub fn demo_destinations() -> Vec<Destination> {
    let d = |id: &str, name: &str, aliases: &[&str], category| {
        Destination::named(id, name, aliases, category, Point2::new(0.0, 0.0))
    };
    let mut out: Vec<Destination> = (101..=110)
        .map(|n| {
            d(
                &format!("room-{n}"),
                &format!("Room {n}"),
                &[],
                Category::Room,
            )
        })
        .collect();
    let rest = ["restroom", "toilet", "bathroom", "washroom"];
    let mut west = rest.to_vec();
    west.push("restroom west");
    let mut east = rest.to_vec();
    east.push("restroom east");
    out.push(d(
        "restroom-west",
        "West restroom",
        &west,
        Category::Restroom,
    ));
    out.push(d(
        "restroom-east",
        "East restroom",
        &east,
        Category::Restroom,
    ));
    out.push(d(
        "water-fountain",
        "Water fountain",
        &["fountain", "drinking fountain", "water"],
        Category::WaterFountain,
    ));
    out.push(d(
        "fire-extinguisher",
        "Fire extinguisher",
        &["extinguisher"],
        Category::FireExtinguisher,
    ));
    out.push(d(
        "exit",
        "Exit",
        &["main entrance", "way out", "entrance"],
        Category::Exit,
    ));
    out
}
