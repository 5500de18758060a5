//! The demo building, the dialog, the planner, the sim localizer and the walker together.

use waymark::config::Config;
use waymark::demo::{DemoArgs, Speaker, simulate};

fn args(say: &[&str], blackout: &str, seed: u64) -> DemoArgs {
    DemoArgs {
        say: say.iter().map(|s| s.to_string()).collect(),
        blackout: blackout.to_string(),
        seed,
        ..DemoArgs::default()
    }
}

#[test]
fn default_demo_runs_to_arrival() {
    let cfg = Config::load(None).unwrap();
    let (out, _, _) = simulate(&cfg, &DemoArgs::default()).unwrap();
    for l in &out.transcript {
        println!("{l}");
    }
    assert!(out.arrived, "the demo did not arrive");
    assert_eq!(out.destination_id.as_deref(), Some("room-104"));
    let d = out.final_distance_m.unwrap();
    assert!(
        d <= cfg.dialog.guidance.arrival_radius_m + 0.3,
        "ended {d:.2} m from the goal"
    );
    assert_eq!(out.bumps, 0, "the walker bumped into a wall");
    let last = out
        .transcript
        .iter()
        .rev()
        .find(|l| l.speaker == Speaker::System)
        .unwrap();
    assert!(
        last.text.starts_with("You have arrived at room 104"),
        "{}",
        last.text
    );
}

#[test]
fn no_movement_prompt_on_a_stale_pose() {
    let cfg = Config::load(None).unwrap();
    // A long blackout in the middle of the walk.
    let (out, _, _) = simulate(&cfg, &args(&["go to room 109", "yes"], "12:20", 3)).unwrap();
    assert!(out.arrived);
    let moving: Vec<_> = out
        .prompts
        .iter()
        .filter(|(_, p, _)| p.is_movement())
        .collect();
    assert!(!moving.is_empty());
    for (t, p, fresh) in &moving {
        assert!(*fresh, "movement prompt {p:?} at {t:.2} s on a stale pose");
    }
    let texts: Vec<&str> = out.transcript.iter().map(|l| l.text.as_str()).collect();
    let asked_to_stop = texts
        .iter()
        .filter(|t| t.starts_with("Please stop, I am looking for a marker"))
        .count();
    assert_eq!(asked_to_stop, 1, "{texts:#?}");
}

#[test]
fn every_room_is_reachable_from_the_start() {
    let cfg = Config::load(None).unwrap();
    for n in [101, 102, 105, 107, 110] {
        let say = format!("take me to room {n}");
        let (out, _, _) = simulate(&cfg, &args(&[&say, "yes"], "none", n)).unwrap();
        assert!(out.arrived, "did not arrive at room {n}");
        assert_eq!(out.destination_id, Some(format!("room-{n}")));
    }
}

#[test]
fn nearest_restroom_goes_by_walking_distance() {
    let cfg = Config::load(None).unwrap();
    let (out, building, _) = simulate(
        &cfg,
        &args(&["take me to the nearest restroom", "yes"], "none", 2),
    )
    .unwrap();
    assert!(out.arrived);
    let id = out.destination_id.unwrap();
    let dest = building.destination(&id).unwrap();
    assert_eq!(dest.category, waymark_maps::destination::Category::Restroom);
}
