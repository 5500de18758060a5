//! `waymark plan` on the public maps of `../shared/data/maps`.

use waymark::config::Config;
use waymark::plan::{MarkerArgs, PlanArgs, run};

use crate::sites::shared_maps;

#[test]
fn plan_writes_graph_picture_and_bundle() {
    let Some(maps) = shared_maps() else { return };
    let out = tempfile::tempdir().unwrap();
    // Markers are tested on the demo building (`placement`); here the graph only.
    let args = PlanArgs {
        map: Some(maps.join("willow/map.yaml")),
        out: Some(out.path().to_path_buf()),
        quiet: true,
        markers: MarkerArgs {
            markers: false,
            ..MarkerArgs::default()
        },
        ..PlanArgs::default()
    };
    run(&Config::load(None).unwrap(), &args).unwrap();
    for f in ["graph.json", "plan.png", "willow.waymark.json"] {
        assert!(out.path().join(f).is_file(), "{f} missing");
    }
    let bytes = std::fs::read(out.path().join("willow.waymark.json")).unwrap();
    let bundle = waymark_maps::bundle::MapBundle::from_json_bytes(&bytes).unwrap();
    assert_eq!((bundle.grid.width, bundle.grid.height), (584, 526));
    assert!(bundle.graph.edges.len() > 20);
}

#[test]
fn plan_of_a_missing_map_is_a_clear_error() {
    let out = tempfile::tempdir().unwrap();
    let args = PlanArgs {
        map: Some(out.path().join("nope.yaml")),
        out: Some(out.path().join("o")),
        quiet: true,
        ..PlanArgs::default()
    };
    let err = run(&Config::load(None).unwrap(), &args).unwrap_err();
    let msg = format!("{err:#}");
    assert!(msg.contains("nope.yaml"), "{msg}");
    assert!(
        !out.path().join("o").exists(),
        "nothing may be written for a map that cannot be read"
    );
}
