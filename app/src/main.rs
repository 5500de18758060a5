//! The `waymark` command line: the simulated demo walk, and map preparation.
//!
//! Wiring only: every algorithm lives in `waymark-maps`, every word in `waymark-voice`,
//! every device (real or simulated) in `waymark-backends`.

use waymark::{
    config, demo, eval_cmd, follow_cmd, guide, listen_cmd, map_cmd, plan, rig_check, store_cmd,
    sweep,
};

#[cfg(feature = "opencv")]
use waymark::{calibrate_cmd, detect_cmd};

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// waymark: voice-first indoor navigation for blind and visually impaired people.
///
/// A wearer says "Take me to room 104", confirms, and is guided by short spoken prompts
/// from ArUco markers that a pan-tilt camera keeps in view. Without a real rig, `demo`
/// runs the whole loop on a simulated building with a simulated walker.
#[derive(Parser, Debug)]
#[command(name = "waymark", version, about, long_about)]
struct Cli {
    /// Configuration file (TOML). Also read from $WAYMARK_CONFIG. Without one, defaults
    /// are used (the simulated building, metres, novice verbosity).
    #[arg(long, global = true, env = "WAYMARK_CONFIG")]
    config: Option<PathBuf>,

    /// More log output (repeat for more). Logs go to stderr and never speak.
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    verbose: u8,

    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Guide a simulated wearer through the demo building, printing a timestamped
    /// transcript of everything said and heard.
    ///
    /// Without arguments it runs a scripted conversation ("take me to room one oh
    /// four", "yes", ...) to arrival. With --interactive you type what the wearer says.
    /// It writes demo.png (map, path graph, route, walked track) and transcript.txt.
    Demo(demo::DemoArgs),

    /// The navigation loop with real speech: a WAV file or the microphone in, spoken
    /// prompts out, on the demo building with the simulated walker.
    ///
    /// --voice wav --input IN.wav (the scripted mode) feeds the WAV through the
    /// endpointer and the recognizer into the dialog and writes every prompt as a
    /// numbered WAV (001.wav, …) plus transcript.txt (what was heard and said, when) and
    /// guide.png into --out. --voice mic listens live (feature `cpal`); --voice text
    /// reads typed lines. The recognizer and speaker are the best compiled in
    /// (pocketsphinx and espeak-ng in a `full` build); `[voice]` in the config picks
    /// others (vosk with a model, tts through speech-dispatcher).
    Guide(guide::GuideArgs),

    /// The rig: `waymark rig check` lists the devices with the configured ones marked,
    /// sweeps the turret, plays a test prompt, records the microphone and reports the
    /// markers in view. Every failure says what to check; exits 1 when one failed.
    Rig(rig_check::RigArgs),

    /// Drive the robot along a planned route with the pure pursuit follower (1 m
    /// look-ahead) on the marker poses, and report the cross-track error: the paper's
    /// path-following check.
    ///
    /// `--from` is where the robot starts, `--to` where it goes. The base is `[base]`
    /// (sim by default), the localizer `[localizer]`, the follower `[follow]`.
    Follow(follow_cmd::FollowArgs),

    /// What the recognizer hears in recordings and what the dialog would do with it: for
    /// bringing up a rig's microphone and for scoring speech recognition.
    ///
    /// Each WAV goes through the endpointer and the configured recognizer (grammar from
    /// --bundle/--map, default the demo building); each utterance prints what was heard,
    /// its confidence, and the decision (accepted / asked about / rejected and why) with
    /// the intent. --json prints one object per file (file, heard, confidence, accepted,
    /// reason, intent, destination …). --manifest scores an evaluation set
    /// (scripts/make-eval-set.sh) and prints the table; --noise BED.wav --snr DB plays
    /// each file in noise, the noise running before and after the speech.
    Listen(listen_cmd::ListenArgs),

    /// Prepare a ROS map for navigation: map.yaml in, path graph, markers, pictures and
    /// a summary out.
    ///
    /// Computes the clearance map (exact Euclidean distance transform), the Voronoi
    /// skeleton of free space and the path graph, then places the marker cuboids (the
    /// paper's algorithm, ours and a proven lower bound), gives them faces, associates
    /// path points and destinations with markers and audits the hand-over. Writes into
    /// --out: the bundle (`NAME.waymark.json`), graph.json, plan.png, coverage.png, the
    /// placement sheet (placement.csv, placement.json), printable faces
    /// (markers-NN.svg) and summary.txt. `--demo` plans the embedded demo building.
    Plan(plan::PlanArgs),

    /// The paper's experiment: markers against tracking range, for both algorithms and
    /// the lower bound. Prints a Markdown table; writes sweep.md and sweep.png.
    Sweep(sweep::SweepArgs),

    /// Build an occupancy map with known poses, as the paper's mapping: 20 cells/m,
    /// ranges clipped to 3.5 m.
    ///
    /// --carmen LOG.gz replays a CARMEN laser log with corrected poses; it writes
    /// map.yaml + map.pgm (ROS map_server) and map.png into --out and prints a summary
    /// (scans, skipped corrupt lines, rejected pose jumps, map size, time).
    ///
    /// --sim [demo|lab|both] drives the simulated mapping robot through a simulated site
    /// (turret and marker observations with the paper's noise, simulated URG-04LX),
    /// surveys the markers (the paper's chain of transitions and our pose graph), maps,
    /// and evaluates against the ground truth (ADNN, RMSE, ATE); it writes the maps, the
    /// marker database, trajectories, overlay.png per site and summary.md into --out.
    ///
    /// --survey is the live mapping run on the robot's devices (the laser of --laser and
    /// --port, the turret camera of the configuration's [localizer]): Enter switches
    /// marker, q ends; everything is recorded into --out/survey.jsonl as it happens, then
    /// the survey is solved and the map written. --recording FILE builds it again from
    /// such a recording. Needs a build with `--features opencv`.
    Map(map_cmd::MapArgs),

    /// Evaluate a built map against a ground-truth map as the paper (after Yagfarov et
    /// al. 2018): threshold (unknown → free), thin to one cell, align with 2D ICP, then
    /// ADNN and RMSE (cells and metres), and the ATE of a trajectory if given.
    ///
    /// Prints a summary (or one JSON object with --json) and writes overlay.png into
    /// --out (default: the built map's folder): truth black, aligned built map red.
    Eval(eval_cmd::EvalArgs),

    /// Detect ArUco markers in an image and estimate their poses: one JSON line per
    /// marker with --json (`id`, `corners` in pixels, `rvec`, `tvec` in metres in the
    /// camera frame), else a short table. Needs a build with `--features opencv`.
    Detect(detect_cmd::DetectArgs),

    /// The camera's intrinsics from photos of a printed chessboard or ChArUco board:
    /// writes the OpenCV YAML that `[localizer.camera] intrinsics` and `detect --camera`
    /// read, and prints the RMS reprojection error. Needs a build with `--features
    /// opencv`.
    Calibrate(calibrate_cmd::CalibrateArgs),

    /// Add a bundle file as the next version of a site in the map store (`[map_store]`,
    /// or --store DIR); --make-current also makes it the version wearables load, moving
    /// "current" only from where it was (another publisher meanwhile is an error, not an
    /// overwrite).
    Publish(store_cmd::PublishArgs),

    /// The sites in the map store: each one's current version, when it was published,
    /// how many versions it has.
    Sites(store_cmd::SitesArgs),

    /// Make another version of a site current (older: a rollback; the versions stay).
    Rollback(store_cmd::RollbackArgs),

    /// The configuration file: check it, or print every key with its default.
    ///
    /// Without options, reads the file given with --config (or $WAYMARK_CONFIG), checks
    /// it (unknown keys, values that would endanger the wearer) and prints the settings
    /// in effect. --print-default prints a complete configuration file: every section
    /// and key with its default value and what it means (it parses back to the
    /// defaults).
    Config(config::ConfigArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    init_logging(cli.verbose);
    let result = config::Config::load(cli.config.as_deref()).and_then(|cfg| match cli.command {
        Command::Demo(args) => demo::run(&cfg, &args),
        Command::Guide(mut args) => {
            // SIGINT or SIGTERM: the loop cuts the prompt, parks the turret and returns;
            // the process then exits 0. (Typed input keeps the default: Ctrl-C ends it.)
            if args.voice != guide::VoiceMode::Text {
                let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
                for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
                    if let Err(e) =
                        signal_hook::flag::register(signal, std::sync::Arc::clone(&stop))
                    {
                        tracing::warn!("cannot watch signal {signal}: {e}");
                    }
                }
                args.stop = Some(stop);
            }
            guide::run(&cfg, &args)
        }
        Command::Plan(args) => plan::run(&cfg, &args),
        Command::Follow(args) => follow_cmd::run(&cfg, &args),
        Command::Rig(args) => rig_check::run(&cfg, &args),
        Command::Sweep(args) => sweep::run(&cfg, &args),
        Command::Map(args) => {
            // SIGINT or SIGTERM ends a live survey: the recording is closed, the map built.
            let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
            if args.survey {
                for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
                    if let Err(e) =
                        signal_hook::flag::register(signal, std::sync::Arc::clone(&stop))
                    {
                        tracing::warn!("cannot watch signal {signal}: {e}");
                    }
                }
            }
            map_cmd::run(&cfg, &args, &stop)
        }
        Command::Eval(args) => eval_cmd::run(&args),
        Command::Listen(args) => listen_cmd::run(&cfg, &args),
        Command::Detect(args) => detect_cmd::run(&args),
        Command::Calibrate(args) => calibrate_cmd::run(&args),
        Command::Publish(args) => store_cmd::publish(&cfg, &args).map(|_| ()),
        Command::Sites(args) => store_cmd::sites(&cfg, &args),
        Command::Rollback(args) => store_cmd::rollback(&cfg, &args).map(|_| ()),
        Command::Config(args) => config::run(&cfg, &args),
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // The reader of our output went away (`waymark … | head`): nothing more to say.
        Err(err) if waymark::files::is_broken_pipe(&err) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::FAILURE
        }
    }
}

/// `waymark calibrate` in a build without OpenCV: the command exists and says so.
#[cfg(not(feature = "opencv"))]
mod calibrate_cmd {
    /// Whatever was given.
    #[derive(clap::Args, Debug)]
    pub struct CalibrateArgs {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true, hide = true)]
        _args: Vec<String>,
    }

    pub fn run(_: &CalibrateArgs) -> anyhow::Result<()> {
        anyhow::bail!(
            "waymark was built without the `opencv` feature; rebuild with `--features opencv`"
        )
    }
}

/// `waymark detect` in a build without OpenCV: the command exists and says so.
#[cfg(not(feature = "opencv"))]
mod detect_cmd {
    /// Whatever was given.
    #[derive(clap::Args, Debug)]
    pub struct DetectArgs {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true, hide = true)]
        _args: Vec<String>,
    }

    pub fn run(_: &DetectArgs) -> anyhow::Result<()> {
        anyhow::bail!(
            "waymark was built without the `opencv` feature; rebuild with `--features opencv`"
        )
    }
}

fn init_logging(verbose: u8) {
    let default = match verbose {
        0 => "warn",
        1 => "info",
        2 => "debug",
        _ => "trace",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_env("WAYMARK_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .init();
}
