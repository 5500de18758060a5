//! The simulated mapping run (`waymark map --sim`): survey, maps and the paper's
//! evaluation on both simulated sites, and the command's bad input.

use std::path::Path;

use waymark::config::Config;
use waymark::map_cmd::{MapArgs, run as map_run};
use waymark::map_sim::{SiteReport, Variant, map_site, run};
use waymark_backends::sim::demo_building;
use waymark_backends::sim::lab::lab_building;
use waymark_backends::sim::survey::{SurveyConfig, demo_route, lab_route};
use waymark_maps::mapping::MappingConfig;
use waymark_maps::ros;

fn variant(r: &SiteReport, v: Variant) -> &waymark::map_sim::VariantReport {
    let Some(found) = r.variants.iter().find(|x| x.variant == v) else {
        panic!("no {v:?} variant");
    };
    found
}

fn print(r: &SiteReport) {
    println!("{}", waymark::map_sim::table(std::slice::from_ref(r)));
}

/// What must hold on a site: the true-pose reference is near the procedure's floor,
/// every surveyed map is within two cells of the truth, and the moving average beats
/// the raw poses. Whether the pose graph beats the chain is the caller's to check: it
/// does where the route closes real loops (the lab).
fn check_site(r: &SiteReport) {
    print(r);
    let truth = variant(r, Variant::Truth);
    assert!(truth.ate.rmse_m < 1e-6, "{}", truth.ate.rmse_m);
    assert!(truth.map_eval.forward.adnn_cells() < 1.5);
    for v in &r.variants {
        let f = &v.map_eval.forward;
        assert!(
            f.adnn_cells() < 2.0,
            "{:?}: ADNN {} cells",
            v.variant,
            f.adnn_cells()
        );
        assert!(
            f.rmse_cells() < 3.0,
            "{:?}: RMSE {} cells",
            v.variant,
            f.rmse_cells()
        );
        assert!(
            v.ate.rmse_m < 0.15,
            "{:?}: ATE {} m",
            v.variant,
            v.ate.rmse_m
        );
        assert!(v.stats.scans_integrated > r.scans / 2);
    }
    let (raw, smooth, graph) = (
        variant(r, Variant::Raw),
        variant(r, Variant::Smoothed),
        variant(r, Variant::PoseGraph),
    );
    assert!(smooth.ate.rmse_m < raw.ate.rmse_m);
    // The pose graph stays within a cell of the chain everywhere.
    assert!(graph.ate.rmse_m < smooth.ate.rmse_m + 0.05);
    // Never a stale pose: a scan without a fresh marker pose is skipped, and the
    // counts add up.
    for v in &r.variants {
        assert_eq!(
            v.stats.scans_integrated
                + v.stats.scans_rejected_jump
                + v.stats.scans_empty
                + v.scans_without_pose,
            r.scans
        );
    }
}

#[test]
fn lab_survey_maps_within_two_cells_and_the_pose_graph_helps() {
    let r = map_site(
        &lab_building(),
        &lab_route(),
        &SurveyConfig::default(),
        &MappingConfig::default(),
    )
    .unwrap();
    assert_eq!(r.site, "lab");
    check_site(&r);
    // Real loops: the pose graph beats the paper's chain on markers and trajectory.
    let (smooth, graph) = (
        variant(&r, Variant::Smoothed),
        variant(&r, Variant::PoseGraph),
    );
    assert!(graph.ate.rmse_m < smooth.ate.rmse_m);
    assert!(graph.markers.mean_position_m < smooth.markers.mean_position_m);
    assert!(graph.markers.max_position_m < smooth.markers.max_position_m);
}

/// The corridor is a cross: its "loops" are out-and-back revisits of one chain. With
/// the demo's 23 cuboids (placed for the wearer's camera, 3.2–3.5 m apart) the graph
/// cuts the drift from the anchor but no longer beats the chain's ATE (0.091 m against
/// 0.078 m in one run): more cuboids, more transition edges, each with its noise.
#[test]
fn corridor_survey_maps_within_two_cells_and_the_graph_cuts_the_drift() {
    let r = map_site(
        &demo_building(),
        &demo_route(),
        &SurveyConfig::default(),
        &MappingConfig::default(),
    )
    .unwrap();
    check_site(&r);
    assert!(r.survey.counts.loop_closures >= 5);
    let (smooth, graph) = (
        variant(&r, Variant::Smoothed),
        variant(&r, Variant::PoseGraph),
    );
    assert!(graph.markers_from_anchor.max_position_m < smooth.markers_from_anchor.max_position_m);
}

fn args(out: &Path) -> MapArgs {
    MapArgs {
        carmen: None,
        sim: Some(waymark::map_sim::SimSite::Lab),
        out: out.to_path_buf(),
        cells_per_m: 20.0,
        clip_m: 3.5,
        seed: 3,
        survey: false,
        recording: None,
        laser: waymark::map_cmd::LaserKind::Hokuyo,
        port: String::new(),
        cuboids: 12,
        markers: None,
    }
}

#[test]
fn map_sim_writes_maps_markers_trajectories_and_summary() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let reports = run(
        waymark::map_sim::SimSite::Lab,
        &out,
        3,
        &MappingConfig::default(),
    )
    .unwrap();
    assert_eq!(reports.len(), 1);
    let lab = out.join("lab");
    for f in [
        "map.yaml",
        "map.pgm",
        "map.png",
        "map-raw.yaml",
        "map-smoothed.yaml",
        "map-truth-poses.yaml",
        "truth.yaml",
        "markers.json",
        "markers-chain.json",
        "trajectory.csv",
        "truth-trajectory.csv",
        "overlay.png",
    ] {
        assert!(lab.join(f).is_file(), "{f} missing");
    }
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        summary.contains("| lab | pose-graph markers |"),
        "{summary}"
    );
    // The files re-evaluate to the same numbers through `waymark eval`'s code.
    let built = ros::load_map(&lab.join("map.yaml")).unwrap();
    let grid = &variant(&reports[0], Variant::PoseGraph).grid;
    assert_eq!((built.width, built.height), (grid.width, grid.height));
    let occupied =
        |g: &waymark_maps::grid::OccupancyGrid| g.data.iter().filter(|&&v| v == 100).count();
    assert_eq!(occupied(&built), occupied(grid));
    let db: waymark_maps::markers::MarkerDb =
        serde_json::from_slice(&std::fs::read(lab.join("markers.json")).unwrap()).unwrap();
    assert_eq!(
        db.cuboids.len(),
        reports[0].survey.markers_refined.cuboids.len()
    );
    assert_eq!(db.dictionary, "DICT_4X4_100");
}

#[test]
fn bad_map_arguments_are_clear_errors_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let mut a = args(&out);
    a.cells_per_m = 0.0;
    let e = map_run(&Config::default(), &a, &Default::default()).unwrap_err();
    assert!(format!("{e:#}").contains("--cells-per-m"), "{e:#}");
    let mut a = args(&out);
    a.clip_m = f32::NAN;
    let e = map_run(&Config::default(), &a, &Default::default()).unwrap_err();
    assert!(format!("{e:#}").contains("--clip-m"), "{e:#}");
    let mut a = args(&out);
    a.sim = None;
    let e = map_run(&Config::default(), &a, &Default::default()).unwrap_err();
    assert!(format!("{e:#}").contains("--carmen"), "{e:#}");
    assert!(!out.exists());
}
