//! Buildings that are not the demo, prepared once per test run: the Willow Garage office
//! (`../shared/data/maps/willow`) with the destinations written for it
//! (`tests/fixtures/sites/willow/destinations.yaml`), through `waymark plan`.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use waymark::config::Config;
use waymark::plan::{PlanArgs, run};

/// The shared public maps, or `None` (with a message) when absent.
pub fn shared_maps() -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/maps");
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!(
            "skipping: {} is absent (a fresh clone has no shared data)",
            dir.display()
        );
        None
    }
}

/// The destinations file written for the Willow Garage office.
pub fn willow_destinations() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/sites/willow/destinations.yaml")
}

/// The Willow Garage office prepared with its destinations and markers (`waymark plan
/// willow/map.yaml --destinations …`), once per test run: the bundle file. `None` when
/// the shared maps are absent.
#[allow(clippy::unwrap_used, clippy::expect_used)] // test set-up
pub fn willow_bundle() -> Option<&'static Path> {
    static BUNDLE: OnceLock<PathBuf> = OnceLock::new();
    let maps = shared_maps()?;
    Some(BUNDLE.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap().keep();
        let mut cfg = Config::default();
        // The bound's ILP is not what these tests are about.
        cfg.placement.ilp_time_limit_s = 1.0;
        let args = PlanArgs {
            map: Some(maps.join("willow/map.yaml")),
            destinations: Some(willow_destinations()),
            out: Some(dir.clone()),
            quiet: true,
            ..PlanArgs::default()
        };
        run(&cfg, &args).expect("waymark plan willow");
        dir.join("willow.waymark.json")
    }))
}

/// The tests read the prepared bundle back as a wearable would.
#[test]
fn willow_is_prepared_with_its_destinations_snapped_and_covered() {
    let Some(path) = willow_bundle() else { return };
    let bytes = std::fs::read(path).unwrap();
    let b = waymark_maps::bundle::MapBundle::from_json_bytes(&bytes).unwrap();
    assert_eq!(b.destinations.len(), 13);
    for d in &b.destinations {
        let a = d
            .approach
            .expect("every destination has its approach point");
        assert!(
            b.grid.cell_at(a).is_some_and(|c| b.grid.is_free(c)),
            "{} approach {a:?} not free",
            d.id
        );
        assert!(d.nearest_marker.is_some(), "{} has no marker", d.id);
    }
    assert!(!b.markers.cuboids.is_empty());
    let kitchen = b.destinations.iter().find(|d| d.id == "kitchen").unwrap();
    assert_eq!(kitchen.aliases, ["cafe", "lunch room", "break room"]);
}
