//! `waymark follow`: the paper's path-following check. The robot drives itself along
//! the route from `--from` to `--to` with the pure pursuit follower on the marker poses
//! (`waymark_pipeline::follow`), and the cross-track error is reported.
//!
//! The base is `[base]` (the sim base moving the simulated robot by default; `serial`
//! for a real one), the localizer `[localizer]` (sim by default; `aruco` on a rig), the
//! follower `[follow]` (1 m look-ahead).

use std::io::Write as _;

use anyhow::{Context, bail};
use clap::Args;
use waymark_backends::OpenContext;
use waymark_backends::base::BaseConfig;
use waymark_backends::localizer::LocalizerConfig;
use waymark_maps::planner::Planner;
use waymark_maps::pose::position;
use waymark_pipeline::follow::{FollowOptions, FollowRun, follow};
use waymark_pipeline::site::{self, StartAt};

use crate::config::Config;
use crate::site::SiteArgs;

/// Arguments of `waymark follow`.
#[derive(Args, Debug, Clone)]
pub struct FollowArgs {
    /// The building, and where the robot starts (`--from`).
    #[command(flatten)]
    pub site: SiteArgs,
    /// Where to drive: a destination's name or id.
    #[arg(long, value_name = "PLACE")]
    pub to: String,
    /// Give up after this long, seconds.
    #[arg(long, default_value_t = 600.0)]
    pub max_time_s: f64,
    /// Seed of the localizer's noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// One JSON object instead of the summary.
    #[arg(long)]
    pub json: bool,
}

/// A finished run and the route it followed.
pub struct Followed {
    /// The run.
    pub run: FollowRun,
    /// How messages name the building.
    pub label: String,
    /// The destination's id.
    pub to: String,
}

/// Plans the route and drives it.
pub fn simulate(cfg: &Config, args: &FollowArgs) -> anyhow::Result<Followed> {
    let site = args.site.load(cfg)?;
    let bundle = &site.bundle;
    let start: StartAt = args.site.from.as_deref().unwrap_or("").parse()?;
    let start = site::start_pose(bundle, &start, site.demo)
        .with_context(|| format!("cannot start on {}", site.label))?;
    let Some(dest) = site::find_destination(&bundle.destinations, &args.to) else {
        let names: Vec<&str> = bundle
            .destinations
            .iter()
            .map(|d| d.name.as_str())
            .collect();
        bail!(
            "{} has no destination `{}`; it has: {}",
            site.label,
            args.to,
            names.join(", ")
        );
    };
    let planner = Planner::with_config(&bundle.grid, &bundle.graph, None, cfg.planner);
    let route = planner
        .plan(position(&start), dest.goal())
        .with_context(|| format!("no route to {} on {}", dest.name, site.label))?;
    let ctx = site::sim_context(bundle, start);
    let simulated = matches!(cfg.base, BaseConfig::Sim(_));
    if simulated != cfg.localizer.simulated_world() {
        bail!(
            "[base] and [localizer] must both be simulated or both real (base: {}, localizer: {})",
            cfg.base.backend(),
            cfg.localizer.describe()
        );
    }
    let open = OpenContext {
        sim: simulated.then_some(&ctx),
        markers: Some(&bundle.markers),
        rig: waymark_maps::survey::RigGeometry::default(),
    };
    let mut loc_cfg = cfg.localizer.clone();
    if let LocalizerConfig::Sim(c) = &mut loc_cfg {
        c.seed = c.seed.wrapping_add(args.seed);
    }
    let mut localizer = loc_cfg.open(&open).context("cannot start the localizer")?;
    let mut base = cfg.base.open(&open).context("cannot start the base")?;
    let options = FollowOptions {
        max_time_s: args.max_time_s,
        stale_after_s: cfg.dialog.stale_after_s,
        realtime: !simulated || cfg.localizer.on_wall_clock(),
        pursuit: cfg.follow,
        ..FollowOptions::default()
    };
    let run = follow(
        &route,
        localizer.as_mut(),
        base.as_mut(),
        simulated.then_some(&ctx.body),
        &options,
    )?;
    Ok(Followed {
        run,
        label: site.label,
        to: dest.id.clone(),
    })
}

/// Runs `waymark follow`.
pub fn run(cfg: &Config, args: &FollowArgs) -> anyhow::Result<()> {
    let f = simulate(cfg, args)?;
    let r = &f.run;
    let mut out = std::io::stdout().lock();
    if args.json {
        writeln!(
            out,
            "{}",
            serde_json::json!({
                "site": f.label,
                "to": f.to,
                "arrived": r.arrived,
                "route_m": r.route_m,
                "duration_s": r.duration_s,
                "cross_track_rms_m": r.cross_track_rms_m,
                "cross_track_max_m": r.cross_track_max_m,
                "poses": r.poses,
                "stale_steps": r.stale_steps,
                "final_distance_m": r.final_distance_m,
            })
        )?;
    } else {
        writeln!(
            out,
            "{} to {} on {}: {:.1} m in {:.1} s, cross-track RMS {:.1} cm (max {:.1} cm), {} marker poses, stopped {:.1} s for want of a fresh pose, {:.2} m from the end",
            if r.arrived {
                "followed"
            } else {
                "did not reach"
            },
            f.to,
            f.label,
            r.route_m,
            r.duration_s,
            r.cross_track_rms_m * 100.0,
            r.cross_track_max_m * 100.0,
            r.poses,
            r.stale_steps as f64 * FollowOptions::default().step_s,
            r.final_distance_m
        )?;
    }
    if !r.arrived {
        bail!(
            "the robot did not reach {} within {:.0} s",
            f.to,
            args.max_time_s
        );
    }
    Ok(())
}
