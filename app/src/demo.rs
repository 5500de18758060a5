//! `waymark demo`: the whole navigation loop on a simulated building — the embedded demo
//! by default, any prepared bundle with `--bundle FILE` or `--map NAME`.
//!
//! A front-end of the navigation session: [`waymark_pipeline::drive`] runs the loop (the
//! walker moves, the localizer is polled, the session hears the scripted or typed
//! wearer and answers), prompts are "spoken" as text for as long as a voice would take,
//! and the walker obeys each as it starts, as a person would (turn until "Stop.", walk
//! after "Go straight").

use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::Instant;

use anyhow::{Context, bail};
use clap::Args;
use nalgebra::Point2;
use waymark_maps::bundle::MapBundle;
use waymark_maps::pose::position;
use waymark_pipeline::drive::{Ears, Entry, ScriptedWearer, TextMouth, TypedWearer};
use waymark_pipeline::metrics::GuidanceMetrics;
use waymark_pipeline::render::{Canvas, colour};

use crate::config::Config;
use crate::files::write_atomic;
use crate::site::{SiteArgs, parse_blackout, sim_walk};

/// The conversation `waymark demo` runs on the demo building when no `--say` is given.
pub const DEFAULT_SCRIPT: [&str; 4] = [
    "take me to room one oh four",
    "yes",
    "@14 repeat",
    "@30 where am I",
];

/// Arguments of `waymark demo`.
#[derive(Args, Debug, Clone)]
pub struct DemoArgs {
    /// Type what the wearer says, live (the simulation then runs in real time).
    #[arg(long)]
    pub interactive: bool,
    /// What the simulated wearer says, in order, each when the system waits for an
    /// answer; `@SECONDS TEXT` says TEXT at that simulated time instead. Repeatable.
    /// Default on the demo building: "take me to room one oh four", "yes", "@14
    /// repeat", "@30 where am I"; on another building, a trip to its last destination.
    #[arg(long = "say", value_name = "TEXT")]
    pub say: Vec<String>,
    /// A stretch of simulated time in which the camera sees no marker, `START:END` in
    /// seconds (default 17:20, to show that guidance pauses). `none` disables it.
    #[arg(long, default_value = "17:20")]
    pub blackout: String,
    /// The building and where the wearer starts.
    #[command(flatten)]
    pub site: SiteArgs,
    /// Folder for demo.png, transcript.txt and track.csv (the walker's true track).
    #[arg(long, default_value = "demo-out")]
    pub out: PathBuf,
    /// Give up after this much simulated time, seconds.
    #[arg(long, default_value_t = 300.0)]
    pub max_time_s: f64,
    /// Seed of the walker's and the localizer's noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

impl Default for DemoArgs {
    fn default() -> Self {
        Self {
            interactive: false,
            say: Vec::new(),
            blackout: "17:20".to_string(),
            site: SiteArgs::default(),
            out: PathBuf::from("demo-out"),
            max_time_s: 300.0,
            seed: 1,
        }
    }
}

pub use crate::site::Walk;

/// The script: the given lines, else the demo's, else a trip to the last destination.
fn script(args: &DemoArgs, bundle: &MapBundle, demo: bool) -> Vec<String> {
    if !args.say.is_empty() {
        return args.say.clone();
    }
    if demo {
        return DEFAULT_SCRIPT.iter().map(|s| s.to_string()).collect();
    }
    match bundle.destinations.last() {
        Some(d) => vec![format!("take me to {}", d.name), "yes".to_string()],
        None => Vec::new(),
    }
}

/// Runs a walk with these ears, text out; `live` prints each line as it happens.
fn walk_with(
    cfg: &Config,
    args: &DemoArgs,
    ears: Option<&mut dyn Ears>,
    live: bool,
) -> anyhow::Result<Walk> {
    let blackout = parse_blackout(&args.blackout)?;
    let w = sim_walk(cfg, &args.site, args.seed, blackout, args.max_time_s)?;
    let mut scripted;
    let ears: &mut dyn Ears = match ears {
        Some(e) => e,
        None => {
            scripted = ScriptedWearer::new(&script(args, &w.site.bundle, w.site.demo))?;
            &mut scripted
        }
    };
    let mut mouth = TextMouth::new(f64::from(cfg.voice.speaker.rate_wpm()));
    let mut print = |e: &Entry| {
        // A closed output ends the printing, not the walk.
        let _ = crate::outln!("{e}");
    };
    w.run(
        ears,
        &mut mouth,
        live,
        if live { Some(&mut print) } else { None },
    )
}

/// Runs a scripted demo to its end without printing; used by `run` and by tests.
pub fn simulate(cfg: &Config, args: &DemoArgs) -> anyhow::Result<Walk> {
    walk_with(cfg, args, None, false)
}

/// Runs `waymark demo`.
pub fn run(cfg: &Config, args: &DemoArgs) -> anyhow::Result<()> {
    let walk = if args.interactive {
        interactive(cfg, args)?
    } else {
        let started = Instant::now();
        let w = simulate(cfg, args)?;
        for e in &w.journey.entries {
            crate::outln!("{e}")?;
        }
        tracing::info!(
            wall_ms = started.elapsed().as_millis() as u64,
            "simulation finished"
        );
        w
    };
    write_walk(&args.out, "demo.png", &walk)?;
    crate::outln!()?;
    report(&walk, args.interactive)?;
    crate::outln!(
        "wrote {} and {}",
        args.out.join("demo.png").display(),
        args.out.join("transcript.txt").display()
    )?;
    if !walk.journey.arrived && !args.interactive {
        bail!(
            "the simulated walk on {} did not reach its destination",
            walk.label
        );
    }
    Ok(())
}

/// Prints how the walk ended.
pub fn report(walk: &Walk, interactive: bool) -> std::io::Result<()> {
    let j = &walk.journey;
    match (&j.destination_id, walk.final_distance_m) {
        (Some(id), Some(d)) if j.arrived => crate::outln!(
            "arrived at {id} after {:.1} s: walked {:.1} m, ended {:.2} m from the goal, {} bump{}",
            j.duration_s,
            j.walked_m(),
            d,
            j.bumps,
            if j.bumps == 1 { "" } else { "s" }
        )?,
        _ if interactive => crate::outln!("ended after {:.0} s of simulated time", j.duration_s)?,
        _ => crate::outln!(
            "did not arrive within {:.0} s of simulated time",
            j.duration_s
        )?,
    }
    crate::outln!("{}", GuidanceMetrics::of(j))
}

/// Writes the transcript and the picture of a walk into `out` (created here).
pub fn write_walk(out: &Path, picture: &str, walk: &Walk) -> anyhow::Result<()> {
    std::fs::create_dir_all(out)
        .with_context(|| format!("cannot create output folder {}", out.display()))?;
    let mut transcript = format!("localizer: {}\n", walk.localizer);
    transcript.extend(walk.journey.entries.iter().map(|e| format!("{e}\n")));
    transcript.push_str(&format!("{}\n", counts_line(&walk.journey)));
    write_atomic(&out.join("transcript.txt"), transcript.as_bytes())?;
    write_atomic(&out.join("track.csv"), track_csv(&walk.journey).as_bytes())?;
    write_atomic(&out.join(picture), &picture_png(walk)?)
}

/// What the localizer counted, in one line for the transcript and the console.
pub fn counts_line(j: &waymark_pipeline::drive::Journey) -> String {
    let c = &j.localizer;
    if c.frames == 0 {
        return "localizer: no camera frames (simulated poses)".to_owned();
    }
    format!(
        "localizer: {} camera frames, {} poses from the detector, {} hand-overs, {} re-acquisitions, {} stalled grabs, {} device faults ({} recovered)",
        c.frames, c.poses, c.handovers, c.reacquisitions, c.stalls, c.faults, c.recoveries
    )
}

/// The walker's true track, one pose per line: time (s), x and y (m, map frame),
/// heading (degrees, counter-clockwise from the map's x axis).
pub fn track_csv(journey: &waymark_pipeline::drive::Journey) -> String {
    let mut csv = String::from("t_s,x_m,y_m,heading_deg\n");
    for (t, pose) in journey.track_t_s.iter().zip(&journey.track) {
        let p = waymark_maps::pose::position(pose);
        let h = waymark_maps::pose::heading(pose).to_degrees();
        csv.push_str(&format!("{t:.2},{:.3},{:.3},{h:.1}\n", p.x, p.y));
    }
    csv
}

/// The map, path graph, markers, route, walked track and destinations as a PNG.
pub fn picture_png(walk: &Walk) -> anyhow::Result<Vec<u8>> {
    let b = &walk.bundle;
    let mut canvas = Canvas::of_grid(&b.grid, 1400);
    canvas.graph(&b.graph);
    canvas.markers(&b.markers);
    if let Some(route) = &walk.journey.route {
        canvas.polyline(&route.waypoints, canvas.route_width(), colour::ROUTE);
    }
    let track: Vec<Point2<f64>> = walk.journey.track.iter().map(position).collect();
    canvas.polyline(&track, (canvas.route_width() * 0.6).max(1.0), colour::TRACK);
    for d in &b.destinations {
        canvas.disc(d.position, canvas.point_radius(), colour::DESTINATION);
    }
    Ok(canvas.encode_png()?)
}

/// The interactive demo: lines typed on stdin are what the wearer says; the simulation
/// runs in real time until end of input or `quit`.
fn interactive(cfg: &Config, args: &DemoArgs) -> anyhow::Result<Walk> {
    let (tx, rx) = mpsc::channel();
    std::thread::Builder::new()
        .name("stdin".to_string())
        .spawn(move || {
            for line in std::io::stdin().lock().lines() {
                let Ok(line) = line else { break };
                let line = line.trim().to_string();
                if line == "quit" || line == "exit" || tx.send(line).is_err() {
                    break;
                }
            }
        })
        .context("cannot start the input thread")?;
    crate::outln!(
        "You are the wearer. Type what you say (e.g. \"take me to room 104\"), `quit` to end."
    )?;
    let mut typed = TypedWearer::new(rx);
    walk_with(cfg, args, Some(&mut typed), true)
}
