//! `waymark rig check`: bring-up of a rig from its configuration, one step per device.
//!
//! 1. **devices**: the cameras (`/dev/video*`), serial ports and audio devices of this
//!    machine, with the ones the configuration names marked;
//! 2. **turret**: sweeps the configured turret through pan −60°, 0°, +60° and tilt +20°,
//!    reporting where the firmware said it got, then parks it;
//! 3. **speaker**: says a test prompt on the configured speaker;
//! 4. **microphone**: records two seconds and reports the level;
//! 5. **markers**: grabs frames from the configured camera and reports every marker face in
//!    view with its distance (the bundle's dictionary and marker size).
//!
//! Every step runs whatever the others did; a failed step says what to check. The command
//! exits 1 when a step failed. With `packaging/rig-sim.toml` it checks the
//! hardware-in-the-loop simulation (the turret emulator, the rendered camera at the start
//! place of `--from`).

use std::io::Write as _;
use std::time::{Duration, Instant};

use anyhow::bail;
use clap::{Args, Subcommand};
use waymark_backends::OpenContext;
use waymark_backends::localizer::LocalizerConfig;
use waymark_backends::turret::TurretConfig;
use waymark_pipeline::site::{self, StartAt};

use crate::config::Config;
use crate::site::SiteArgs;

/// `waymark rig …`.
#[derive(Args, Debug, Clone)]
pub struct RigArgs {
    /// What to do.
    #[command(subcommand)]
    pub command: RigCommand,
}

/// The rig's subcommands.
#[derive(Subcommand, Debug, Clone)]
pub enum RigCommand {
    /// Check every configured device: list them, sweep the turret, play a prompt, record
    /// the microphone, look for markers.
    Check(CheckArgs),
}

/// Arguments of `waymark rig check`.
#[derive(Args, Debug, Clone)]
pub struct CheckArgs {
    /// The building whose markers to look for (its dictionary and marker size), and for
    /// a simulated camera where it stands (`--from`).
    #[command(flatten)]
    pub site: SiteArgs,
    /// How long to record the microphone, seconds.
    #[arg(long, default_value_t = 2.0)]
    pub record_s: f64,
}

/// How a step went.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// It worked.
    Passed,
    /// It failed; its lines say what to check.
    Failed,
    /// Nothing to check (not configured, or not in this build).
    Skipped,
}

/// One step's result.
#[derive(Clone, Debug)]
pub struct Step {
    /// The step.
    pub name: &'static str,
    /// How it went.
    pub outcome: Outcome,
    /// What it found, and on failure what to check.
    pub lines: Vec<String>,
}

impl Step {
    fn new(name: &'static str) -> Self {
        Self {
            name,
            outcome: Outcome::Passed,
            lines: Vec::new(),
        }
    }

    fn fail(&mut self, line: String) {
        self.outcome = Outcome::Failed;
        self.lines.push(line);
    }

    fn skip(mut self, line: &str) -> Self {
        self.outcome = Outcome::Skipped;
        self.lines.push(line.to_owned());
        self
    }
}

/// Runs every step (errors only for a building that cannot be loaded).
pub fn check(cfg: &Config, args: &CheckArgs) -> anyhow::Result<Vec<Step>> {
    let site = args.site.load(cfg)?;
    let start: StartAt = args.site.from.as_deref().unwrap_or("").parse()?;
    let start = site::start_pose(&site.bundle, &start, site.demo)?;
    let sim = site::sim_context(&site.bundle, start);
    let ctx = OpenContext {
        sim: cfg.localizer.simulated_world().then_some(&sim),
        markers: Some(&site.bundle.markers),
        rig: waymark_maps::survey::RigGeometry::default(),
    };
    // The turret's own context: a sim turret needs the simulated world even with a real
    // camera, for this check.
    let turret_ctx = OpenContext {
        sim: Some(&sim),
        ..ctx
    };
    Ok(vec![
        devices(cfg),
        turret(cfg, &turret_ctx),
        speaker(cfg),
        microphone(cfg, args.record_s),
        markers(cfg, &ctx),
    ])
}

fn configured_turret(cfg: &Config) -> Option<&TurretConfig> {
    match &cfg.localizer {
        LocalizerConfig::Aruco(a) => Some(&a.turret),
        _ => None,
    }
}

fn devices(cfg: &Config) -> Step {
    let mut step = Step::new("devices");
    let mut cameras: Vec<String> = std::fs::read_dir("/dev")
        .map(|d| {
            d.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with("video"))
                .map(|n| format!("/dev/{n}"))
                .collect()
        })
        .unwrap_or_default();
    cameras.sort();
    let wanted_camera = match &cfg.localizer {
        LocalizerConfig::Aruco(a) => match &a.camera {
            waymark_backends::camera::CameraConfig::Opencv(c) => match &c.source {
                waymark_backends::camera::CameraSource::Device(i) => Some(format!("/dev/video{i}")),
                _ => None,
            },
            _ => None,
        },
        _ => None,
    };
    step.lines.push(format!(
        "cameras: {}",
        listing(&cameras, wanted_camera.as_deref(), "[localizer.camera]")
    ));
    if let Some(w) = &wanted_camera
        && !cameras.contains(w)
    {
        step.fail(format!(
            "the configured camera {w} is not there: check its USB cable, `ls -l /dev/video* \
             /dev/waymark-camera` and the udev rule (RIG.md, step 3)"
        ));
    }
    let mut ports: Vec<String> = serialport::available_ports()
        .map(|p| p.into_iter().map(|p| p.port_name).collect())
        .unwrap_or_default();
    for link in ["/dev/waymark-turret", "/dev/waymark-laser"] {
        if std::path::Path::new(link).exists() {
            ports.push(link.to_owned());
        }
    }
    ports.sort();
    let wanted_port = match configured_turret(cfg) {
        Some(TurretConfig::Serial(c)) if !c.emulator => Some(c.port.clone()),
        _ => None,
    };
    step.lines.push(format!(
        "serial ports: {}",
        listing(&ports, wanted_port.as_deref(), "[localizer.turret]")
    ));
    if let Some(p) = &wanted_port
        && !std::path::Path::new(p).exists()
    {
        step.fail(format!(
            "the turret's port {p} is not there: check the controller's USB cable and \
             power, and the udev rule (RIG.md, step 3)"
        ));
    }
    step.lines.push(audio_devices(cfg));
    step
}

#[cfg(feature = "cpal")]
fn audio_devices(cfg: &Config) -> String {
    let list = waymark_voice::audio::cpal::device_list();
    format!(
        "audio devices: {} (configured: input {}, output {})",
        if list.is_empty() {
            "none".to_owned()
        } else {
            list.join("; ")
        },
        cfg.voice.audio.input.as_deref().unwrap_or("the default"),
        cfg.voice.audio.output.as_deref().unwrap_or("the default")
    )
}

#[cfg(not(feature = "cpal"))]
fn audio_devices(_: &Config) -> String {
    "audio devices: not listed (this build has no `cpal` feature)".to_owned()
}

fn listing(found: &[String], wanted: Option<&str>, by: &str) -> String {
    if found.is_empty() {
        return "none".to_owned();
    }
    found
        .iter()
        .map(|f| {
            if Some(f.as_str()) == wanted {
                format!("{f} ← {by}")
            } else {
                f.clone()
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

fn turret(cfg: &Config, ctx: &OpenContext<'_>) -> Step {
    let step = Step::new("turret");
    let Some(config) = configured_turret(cfg) else {
        return step.skip("no turret: [localizer] is the simulated localizer");
    };
    let mut step = step;
    let what = "check [localizer.turret] (port, baud), the controller's USB cable and the \
                servos' power";
    let mut turret = match config.open(ctx) {
        Ok(t) => t,
        Err(e) => {
            step.fail(format!(
                "cannot open the {} turret: {e}; {what}",
                config.backend()
            ));
            return step;
        }
    };
    step.lines.push(format!("opened: {}", turret.name()));
    for (pan_deg, tilt_deg) in [(-60.0, 0.0), (0.0, 20.0), (60.0, 0.0), (0.0, 0.0)] {
        let (pan, tilt) = (f64::to_radians(pan_deg), f64::to_radians(tilt_deg));
        if let Err(e) = turret.command(pan, tilt) {
            step.fail(format!(
                "the command pan {pan_deg}°, tilt {tilt_deg}° failed: {e}; {what}"
            ));
            return step;
        }
        let started = Instant::now();
        let mut last = None;
        while started.elapsed() < Duration::from_secs(2) {
            match turret.state() {
                Ok(s) => {
                    let settled = s.settled;
                    last = Some(s);
                    if settled {
                        break;
                    }
                }
                Err(e) => {
                    step.fail(format!("no state from the turret: {e}; {what}"));
                    return step;
                }
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        match last {
            Some(s) if s.settled => step.lines.push(format!(
                "pan {pan_deg:+.0}°, tilt {tilt_deg:+.0}°: reached {:+.1}°, {:+.1}° in {:.2} s",
                s.pan_rad.to_degrees(),
                s.tilt_rad.to_degrees(),
                started.elapsed().as_secs_f64()
            )),
            Some(s) => step.fail(format!(
                "pan {pan_deg:+.0}°, tilt {tilt_deg:+.0}°: only {:+.1}°, {:+.1}° after 2 s; \
                 check that nothing blocks the turret and the servos' power",
                s.pan_rad.to_degrees(),
                s.tilt_rad.to_degrees()
            )),
            None => step.fail(format!("no state from the turret; {what}")),
        }
    }
    if let Err(e) = turret.reset() {
        step.fail(format!("cannot park the turret: {e}"));
    }
    step
}

fn speaker(cfg: &Config) -> Step {
    let mut step = Step::new("speaker");
    let output = waymark_voice::speech::AudioOutput {
        device: cfg.voice.audio.output.clone(),
        paced: cfg.voice.audio.paced,
    };
    let what = "check [voice.audio] output and [voice.speaker] (`waymark config`)";
    let mut speaker = match cfg.voice.speaker.open(&output) {
        Ok(s) => s,
        Err(e) => {
            step.fail(format!("cannot open the speaker: {e}; {what}"));
            return step;
        }
    };
    let started = Instant::now();
    if let Err(e) = speaker.speak("This is waymark. Testing the headphones.") {
        step.fail(format!("cannot speak: {e}; {what}"));
        return step;
    }
    while speaker.is_speaking() && started.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(20));
    }
    step.lines.push(format!(
        "said a test prompt through {} in {:.1} s: the wearer should have heard it",
        speaker.name(),
        started.elapsed().as_secs_f64()
    ));
    step
}

#[cfg(feature = "cpal")]
fn microphone(cfg: &Config, record_s: f64) -> Step {
    use waymark_voice::audio::cpal::{Microphone, MicrophoneOptions};
    let mut step = Step::new("microphone");
    let what = "check [voice.audio] input, that the microphone is plugged in and not muted \
                (`alsamixer`)";
    let mic = match Microphone::open_with(
        cfg.voice.audio.input.as_deref(),
        &MicrophoneOptions {
            paced: cfg.voice.audio.paced,
            ..MicrophoneOptions::default()
        },
    ) {
        Ok(m) => m,
        Err(e) => {
            step.fail(format!("cannot open the microphone: {e}; {what}"));
            return step;
        }
    };
    let mut samples: Vec<i16> = Vec::new();
    let want = (record_s.max(0.1) * f64::from(waymark_voice::audio::RATE_HZ)) as usize;
    let started = Instant::now();
    while samples.len() < want && started.elapsed() < Duration::from_secs_f64(record_s + 2.0) {
        match mic.recv_timeout(Duration::from_millis(200)) {
            Ok(Some(chunk)) => samples.extend(chunk),
            Ok(None) => {}
            Err(e) => {
                step.fail(format!("the microphone stopped: {e}; {what}"));
                return step;
            }
        }
    }
    if samples.len() < want / 2 {
        step.fail(format!(
            "only {:.1} s of audio in {:.1} s; {what}",
            samples.len() as f64 / f64::from(waymark_voice::audio::RATE_HZ),
            started.elapsed().as_secs_f64()
        ));
        return step;
    }
    let rms = waymark_voice::audio::rms(&samples);
    // `rms` is of full scale: 1 is 0 dBFS.
    let dbfs = 20.0 * rms.max(1e-9).log10();
    step.lines.push(format!(
        "{}: level {dbfs:.0} dBFS over {:.1} s",
        mic.device_name(),
        samples.len() as f64 / f64::from(waymark_voice::audio::RATE_HZ)
    ));
    if dbfs < -70.0 {
        step.fail(format!("hardly any sound (below −70 dBFS); {what}"));
    }
    step
}

#[cfg(not(feature = "cpal"))]
fn microphone(_: &Config, _: f64) -> Step {
    Step::new("microphone").skip("not in this build: rebuild waymark with `--features cpal`")
}

#[cfg(feature = "opencv")]
fn markers(cfg: &Config, ctx: &OpenContext<'_>) -> Step {
    use waymark_backends::camera::CameraConfig;
    use waymark_backends::vision::{Detector, DetectorConfig, Intrinsics};
    let step = Step::new("markers");
    let LocalizerConfig::Aruco(a) = &cfg.localizer else {
        return step.skip("no camera: [localizer] is the simulated localizer");
    };
    let mut step = step;
    let intrinsics = match &a.camera {
        CameraConfig::Opencv(c) => match Intrinsics::read(&c.intrinsics) {
            Ok(i) => i,
            Err(e) => {
                step.fail(format!(
                    "{e}; run `waymark calibrate` and set [localizer.camera] intrinsics"
                ));
                return step;
            }
        },
        CameraConfig::Sim(c) => {
            let [fx, fy, cx, cy] = c.pinhole();
            Intrinsics::pinhole(fx, fy, cx, cy)
        }
    };
    let Some(db) = ctx.markers else {
        return step.skip("no marker database");
    };
    let detector = db
        .dictionary
        .parse()
        .map_err(|e: waymark_backends::vision::VisionError| e.to_string())
        .and_then(|d| {
            Detector::new(DetectorConfig::new(d, db.marker_length_m), &intrinsics)
                .map_err(|e| e.to_string())
        });
    let mut detector = match detector {
        Ok(d) => d,
        Err(e) => {
            step.fail(format!("cannot set up detection: {e}"));
            return step;
        }
    };
    let mut camera = match a.camera.open(ctx) {
        Ok(c) => c,
        Err(e) => {
            step.fail(format!(
                "cannot open the camera: {e}; check [localizer.camera] and its USB cable"
            ));
            return step;
        }
    };
    let mut seen: std::collections::BTreeMap<u32, f64> = Default::default();
    let mut frames = 0;
    for _ in 0..5 {
        let frame = match camera.grab() {
            Ok(f) => f,
            Err(e) => {
                step.fail(format!(
                    "no frame: {e}; check the camera's USB cable and bandwidth"
                ));
                return step;
            }
        };
        frames += 1;
        let found = frame
            .image
            .to_mat()
            .map_err(|e| e.to_string())
            .and_then(|m| detector.detect(&m).map_err(|e| e.to_string()));
        match found {
            Ok(ds) => {
                for d in ds {
                    let [x, y, z] = d.tvec;
                    seen.insert(d.aruco_id, (x * x + y * y + z * z).sqrt());
                }
            }
            Err(e) => {
                step.fail(format!("detection failed: {e}"));
                return step;
            }
        }
    }
    if seen.is_empty() {
        step.fail(format!(
            "no marker in {frames} frames ({}, {:.0} cm markers): point the camera at a \
             printed face, check the lens, the lighting and the intrinsics file",
            db.dictionary,
            db.marker_length_m * 100.0
        ));
    } else {
        step.lines.push(format!(
            "in view: {}",
            seen.iter()
                .map(|(id, d)| format!("marker {id} at {d:.2} m"))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    step
}

#[cfg(not(feature = "opencv"))]
fn markers(_: &Config, _: &OpenContext<'_>) -> Step {
    Step::new("markers").skip("not in this build: rebuild waymark with `--features opencv`")
}

/// Runs `waymark rig …`.
pub fn run(cfg: &Config, args: &RigArgs) -> anyhow::Result<()> {
    let RigCommand::Check(args) = &args.command;
    let steps = check(cfg, args)?;
    let mut out = std::io::stdout().lock();
    for s in &steps {
        let mark = match s.outcome {
            Outcome::Passed => "ok  ",
            Outcome::Failed => "FAIL",
            Outcome::Skipped => "skip",
        };
        writeln!(out, "[{mark}] {}", s.name)?;
        for l in &s.lines {
            writeln!(out, "       {l}")?;
        }
    }
    let failed: Vec<&str> = steps
        .iter()
        .filter(|s| s.outcome == Outcome::Failed)
        .map(|s| s.name)
        .collect();
    if !failed.is_empty() {
        bail!("rig check failed: {}", failed.join(", "));
    }
    Ok(())
}
