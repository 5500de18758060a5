//! The live mapping survey (`waymark map --survey`) on everything but real photons: the
//! robot driven through the simulated demo building, rendered 1080p frames through the
//! `Camera` trait, OpenCV's detector, the turret keeping the reference cuboid in view,
//! the operator's "switch marker" with its sweep, the simulated URG-04LX; then the
//! recording solved and mapped as the command does, and judged against the truth.
//! Also the command itself on the rig-sim (the serial turret's firmware emulator on a
//! pseudo-terminal, the wall clock), ended by the operator, and the replay of its
//! recording.

use std::io::Write as _;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use waymark::config::Config;
use waymark::map_sim::laser_visible;
use waymark::map_survey::{self, Record, Recording, ScanRecord};
use waymark_backends::OpenContext;
use waymark_backends::laser::{Laser, SimLaser, SimLaserConfig};
use waymark_backends::localizer::LocalizerConfig;
use waymark_backends::sim::survey::demo_route;
use waymark_backends::sim::{Body, SharedBody, SimContext, demo_building};
use waymark_backends::survey_rig::{SurveyEvent, SurveyRig};
use waymark_maps::eval::{self, Alignment, EvalConfig};
use waymark_maps::mapping::MappingConfig;
use waymark_maps::pose::{heading, pose2, position};
use waymark_maps::survey::{CuboidTemplate, RigGeometry, cuboid_floor_pose};

type R<T = ()> = Result<T, Box<dyn std::error::Error>>;

const CONFIG: &str = r#"
[localizer]
backend = "aruco"
frame_rate_hz = 5.0

[localizer.camera]
backend = "sim"

[localizer.turret]
backend = "sim"
"#;

#[test]
fn a_survey_on_rendered_frames_maps_the_building_and_places_its_cuboids() -> R {
    let building = demo_building();
    let world = Arc::new(building.world());
    let route = demo_route();
    // Out of the start corridor, up the north arm and back to the intersection.
    let path = [
        route.waypoints[0],
        route.waypoints[1],
        route.waypoints[2],
        route.waypoints[1],
    ];
    let start = route.start_pose().ok_or("no start")?;
    let body = SharedBody::new(start, 0.0);
    let ctx = SimContext {
        world: Arc::clone(&world),
        body: body.clone(),
    };
    let cfg = Config::parse(CONFIG)?;
    let LocalizerConfig::Aruco(aruco) = &cfg.localizer else {
        return Err("not aruco".into());
    };
    let markers = &world.markers;
    let templates: Vec<CuboidTemplate> = markers
        .cuboids
        .iter()
        .map(CuboidTemplate::from_cuboid)
        .collect();
    let rig_geometry = RigGeometry::default();
    let open = OpenContext {
        sim: Some(&ctx),
        markers: None,
        rig: rig_geometry,
    };
    let mut rig = SurveyRig::open(
        aruco,
        markers.dictionary.parse()?,
        markers.marker_length_m,
        &templates,
        &open,
    )?;
    let laser_cfg = SimLaserConfig::default();
    let base_from_laser = laser_cfg.base_from_laser();
    let mut laser = SimLaser::new(ctx.clone(), laser_cfg)?;
    let mut rec = Recording::default();
    rec.push(Record::Start {
        templates: templates.clone(),
        rig: rig_geometry,
        dictionary: markers.dictionary.clone(),
        marker_length_m: markers.marker_length_m,
        base_from_laser: [
            base_from_laser.translation.x,
            base_from_laser.translation.y,
            base_from_laser.rotation.angle(),
        ],
        devices: "sim".into(),
    });

    // The operator: drives at 0.5 m/s, turns on the spot at 30°/s, and switches marker
    // (standing still) when another cuboid in sight is half a metre nearer than the
    // reference and still 1.2 m away (nearer, it hangs above the camera's view at the
    // reference's tilt), at least a metre after the last switch.
    let dt = 1.0 / 30.0;
    let range_m = 4.25;
    let (mut pose, mut t, mut leg, mut tick) = (start, 0.0f64, 1usize, 0u64);
    let (mut switches, mut failed) = (0, 0);
    let mut last_switch_at = position(&start);
    let mut truth_track = Vec::new();
    while leg < path.len() && t < 600.0 {
        tick += 1;
        t = tick as f64 * dt;
        if !rig.switching() {
            let here = position(&pose);
            let target = path[leg];
            let to = target - here;
            let want = to.y.atan2(to.x);
            let err = waymark_maps::angle::normalize(want - heading(&pose));
            if to.norm() < 0.02 {
                leg += 1;
            } else if err.abs() > 0.01 {
                let turn = err.clamp(-30f64.to_radians() * dt, 30f64.to_radians() * dt);
                pose = pose2(here.x, here.y, heading(&pose) + turn);
            } else {
                let step = to.norm().min(0.5 * dt);
                let p = here + to / to.norm() * step;
                pose = pose2(p.x, p.y, want);
            }
        }
        body.set(Body { pose, stamp_s: t });
        truth_track.push(waymark_maps::eval::trajectory::StampedPose { t_s: t, pose });
        if let Some(step) = rig.step(t)? {
            for o in step.observations {
                rec.push(Record::Observation(o));
            }
            match step.event {
                Some(SurveyEvent::Switched(tr)) => {
                    switches += 1;
                    println!(
                        "[{t:6.1} s] switched {} → {} in {:.1} s",
                        tr.from_cuboid,
                        tr.to_cuboid,
                        tr.end_s - tr.start_s
                    );
                    rec.push(Record::Transition(tr));
                }
                Some(SurveyEvent::SwitchFailed { cuboid }) => {
                    failed += 1;
                    println!("[{t:6.1} s] switch failed, still on {cuboid}");
                }
                Some(SurveyEvent::Anchored { cuboid }) => println!("anchored on {cuboid}"),
                None => {}
            }
            if let (Some(r), false) = (rig.reference(), rig.switching())
                && (position(&pose) - last_switch_at).norm() > 1.0
            {
                let here = position(&pose);
                let d_ref = markers
                    .cuboid(r)
                    .map_or(f64::INFINITY, |c| (c.position.xy() - here).norm());
                if let Some((n, d)) = world.nearest_visible(here, range_m)
                    && n != r
                    && d >= 1.2
                    && d + 0.5 < d_ref
                {
                    rig.switch_marker(t);
                    last_switch_at = here;
                }
            }
        }
        if tick.is_multiple_of(3) {
            let s = laser.scan()?;
            rec.scans.push(ScanRecord::of(&s, t));
        }
    }
    assert_eq!(
        leg,
        path.len(),
        "the route was not driven to its end by {t:.0} s"
    );
    let built = map_survey::build(&rec, &MappingConfig::default())?;
    println!(
        "{:.0} s, {} frames observed, {} scans, {switches} switches ({failed} failed), {} cuboids placed",
        t,
        rec.observations.len(),
        rec.scans.len(),
        built.survey.markers_refined.cuboids.len()
    );
    assert!(switches >= 6, "{switches} switches");
    // The map against the truth, aligned from the anchor's known place (as `map --sim`).
    let anchor = built.survey.anchor_cuboid;
    let (Some(truth_anchor), Some(built_anchor)) = (
        markers.cuboid(anchor),
        built.survey.markers_refined.cuboid(anchor),
    ) else {
        return Err("anchor missing".into());
    };
    let guess = cuboid_floor_pose(truth_anchor) * cuboid_floor_pose(built_anchor).inverse();
    let truth = laser_visible(&building.grid);
    let e = eval::evaluate(
        &built.grid,
        &truth,
        &EvalConfig {
            alignment: Alignment::FromGuess(guess),
            ..EvalConfig::default()
        },
    )?;
    let est: Vec<_> = built
        .survey
        .trajectory_refined
        .iter()
        .map(|&(t_s, pose)| waymark_maps::eval::trajectory::StampedPose { t_s, pose })
        .collect();
    let ate = waymark_maps::eval::trajectory::ate(&est, &truth_track)?;
    println!(
        "trajectory: {} poses, ATE {:.3} m (max {:.3} m)",
        est.len(),
        ate.rmse_m,
        ate.max_m
    );
    println!(
        "map: ADNN {:.3} m ({:.2} cells), RMSE {:.3} m, reverse ADNN {:.3} m",
        e.forward.adnn_m,
        e.forward.adnn_m / e.forward.cell_m,
        e.forward.rmse_m,
        e.reverse.adnn_m
    );
    // Every cuboid placed lies near its true place (through the anchor's frame).
    let mut worst = 0.0f64;
    for c in &built.survey.markers_refined.cuboids {
        let Some(truth_c) = markers.cuboid(c.id) else {
            return Err(format!("cuboid {} is not in the building", c.id).into());
        };
        let p = guess * nalgebra::Point2::new(c.position.x, c.position.y);
        worst = worst.max((p - truth_c.position.xy()).norm());
    }
    println!(
        "worst cuboid position error {worst:.3} m; {} of {} scans integrated",
        built.stats.scans_integrated,
        rec.scans.len()
    );
    // The robot's track and the cuboids within a few centimetres (the simulated survey
    // with the paper's noise: ATE about 5 cm), the walls within two cells. (Scans taken
    // during a switch, while the turret looks away, have no fresh pose and are skipped:
    // the robot stands still then.)
    assert!(ate.rmse_m < 0.10, "ATE {:.3} m", ate.rmse_m);
    assert!(worst < 0.25, "a cuboid {worst:.2} m from its place");
    assert!(
        e.forward.adnn_m < 2.0 * e.forward.cell_m,
        "ADNN {} m",
        e.forward.adnn_m
    );
    assert!(built.survey.markers_refined.cuboids.len() >= 7);
    Ok(())
}

#[test]
fn the_command_records_on_the_rig_sim_until_the_operator_ends_it_and_rebuilds_from_the_file() -> R {
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("survey");
    let cfg_path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../packaging/rig-sim.toml");
    let cfg = Config::load(Some(&cfg_path))?;
    let (tx, rx) = std::sync::mpsc::channel();
    let opts = map_survey::LiveOptions {
        laser: waymark_backends::laser::LaserConfig::Sim(SimLaserConfig::default()),
        templates: demo_building()
            .world()
            .markers
            .cuboids
            .iter()
            .map(CuboidTemplate::from_cuboid)
            .collect(),
        dictionary: demo_building().world().markers.dictionary.clone(),
        marker_length_m: demo_building().world().markers.marker_length_m,
        out: out.clone(),
        mapping: MappingConfig::default(),
    };
    // The robot stands 3.5 m west of cuboid 3, facing it (within the tracking range, and
    // in view of the level turret).
    let sim = SimContext::demo();
    let at = position(&sim.body.true_pose());
    sim.body.set(Body {
        pose: pose2(3.7, at.y, 0.0),
        stamp_s: 0.0,
    });
    let ender = std::thread::Builder::new()
        .name("operator".into())
        .spawn(move || {
            std::thread::sleep(std::time::Duration::from_secs(3));
            let _ = tx.send(map_survey::Command::End);
        })?;
    let summary = map_survey::run_live(
        &cfg,
        &opts,
        &rx,
        &Arc::new(AtomicBool::new(false)),
        Some(&sim),
    )?;
    ender.join().map_err(|_| "operator thread")?;
    println!("{summary}");
    for f in [
        "survey.jsonl",
        "map.yaml",
        "map.pgm",
        "map.png",
        "markers.json",
        "trajectory.csv",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let rec = Recording::read(&out.join("survey.jsonl"))?;
    assert!(rec.scans.len() >= 20, "{} scans in 3 s", rec.scans.len());
    assert!(!rec.observations.is_empty());
    assert!(rec.bad_lines.is_empty());
    // A torn last line (a crash mid-write) is skipped and named; the map is rebuilt.
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .open(out.join("survey.jsonl"))?;
    f.write_all(b"{\"kind\":\"scan\",\"stamp_s\":3.1,\"ang")?;
    drop(f);
    let rec = Recording::read(&out.join("survey.jsonl"))?;
    assert_eq!(rec.bad_lines.len(), 1);
    let again = dir.path().join("again");
    let built = map_survey::build(&rec, &MappingConfig::default())?;
    let text = map_survey::write(&built, &rec, &again)?;
    assert!(text.contains("unreadable lines skipped"), "{text}");
    assert!(again.join("map.yaml").is_file());
    // A second run never overwrites the first's recording.
    let e = map_survey::run_live(
        &cfg,
        &opts,
        &std::sync::mpsc::channel().1,
        &Arc::new(AtomicBool::new(false)),
        Some(&sim),
    )
    .err()
    .ok_or("overwrote the recording")?;
    assert!(
        format!("{e:#}").contains("an earlier run's is kept"),
        "{e:#}"
    );
    Ok(())
}
