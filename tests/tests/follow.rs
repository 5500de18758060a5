//! `waymark follow`: the paper's path-following check on the simulated robot (sim base,
//! sim localizer with the paper's noise, pure pursuit with a 1 m look-ahead): the
//! cross-track RMS stays within the paper's 10 cm on the demo building and on a real
//! map, and a missing place or a broken configuration is a clear error.

use waymark::config::Config;
use waymark::follow_cmd::{FollowArgs, simulate};
use waymark::site::SiteArgs;

fn args(site: SiteArgs, to: &str) -> FollowArgs {
    FollowArgs {
        site,
        to: to.to_owned(),
        max_time_s: 600.0,
        seed: 1,
        json: false,
    }
}

fn check(name: &str, f: &waymark::follow_cmd::Followed) {
    let r = &f.run;
    println!(
        "{name}: {:.1} m in {:.1} s, cross-track RMS {:.1} cm, max {:.1} cm, {} poses, {} stale steps, {:.2} m from the end",
        r.route_m,
        r.duration_s,
        100.0 * r.cross_track_rms_m,
        100.0 * r.cross_track_max_m,
        r.poses,
        r.stale_steps,
        r.final_distance_m
    );
    assert!(r.arrived, "{name}: did not arrive");
    assert!(
        r.cross_track_rms_m <= 0.10,
        "{name}: RMS {:.3} m",
        r.cross_track_rms_m
    );
    assert!(
        r.final_distance_m < 0.3,
        "{name}: {:.2} m",
        r.final_distance_m
    );
}

#[test]
fn the_robot_follows_the_demo_route_within_10_cm_rms() {
    let cfg = Config::default();
    for to in ["room 104", "room 101"] {
        let f = simulate(&cfg, &args(SiteArgs::default(), to)).unwrap();
        check(&format!("demo to {to}"), &f);
    }
}

#[test]
fn the_robot_follows_a_route_through_a_real_building_within_10_cm_rms() {
    let Some(bundle) = crate::sites::willow_bundle() else {
        return;
    };
    let site = SiteArgs {
        bundle: Some(bundle.to_path_buf()),
        from: Some("Reception".into()),
        ..SiteArgs::default()
    };
    let f = simulate(&Config::default(), &args(site, "kitchen")).unwrap();
    check("willow, reception to kitchen", &f);
}

#[test]
fn an_unknown_place_and_a_mixed_world_are_clear_errors() {
    let cfg = Config::default();
    let err = simulate(&cfg, &args(SiteArgs::default(), "the moon"))
        .err()
        .unwrap();
    let msg = format!("{err:#}");
    assert!(msg.contains("no destination `the moon`"), "{msg}");
    assert!(msg.contains("Room 104"), "{msg}");
    // A real base under a simulated localizer would drive a real robot on made-up poses.
    let cfg = Config::parse("[base]\nbackend = \"serial\"\nport = \"/dev/null\"\n").unwrap();
    let err = simulate(&cfg, &args(SiteArgs::default(), "room 104"))
        .err()
        .unwrap();
    assert!(
        format!("{err:#}").contains("both be simulated or both real"),
        "{err:#}"
    );
}
