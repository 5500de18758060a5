//! `waymark map --survey`: the paper's mapping run on the robot's real devices — the
//! laser (`--laser hokuyo --port /dev/waymark-laser`), the turret camera of the rig's
//! `[localizer]` section (`backend = "aruco"`: camera, serial turret) — recorded as it
//! happens, then solved and mapped.
//!
//! The operator drives the robot (teleoperation is the base's own: a joystick, or the
//! console); the turret keeps the reference cuboid in view. At the terminal:
//!
//! - **Enter** — "switch marker" (hold the robot still until the next cuboid is found:
//!   `waymark_backends::survey_rig`, feature `opencv`);
//! - **q** then Enter, end of input, or Ctrl-C / SIGTERM — end the run.
//!
//! Everything the devices deliver is appended to `OUT/survey.jsonl` at once (one JSON
//! object per line, flushed line by line: [`Record`]), so a crash or a power cut loses at
//! most the last line; `waymark map --recording OUT/survey.jsonl --out DIR` builds the
//! map again from it (a torn last line is skipped and reported). At the end the survey
//! solver turns the face observations and the switches into the trajectory and the
//! marker database (the paper's chain and our pose graph), and the scans are integrated
//! with those poses (a scan with no fresh pose is skipped, never mapped on a stale one):
//! `map.yaml` + `map.pgm` (ROS), `map.png`, `markers.json`, `trajectory.csv`, written
//! after everything was computed.
//!
//! The cuboids: `--cuboids N` for N mapping cuboids of four faces (cuboid `k` carries the
//! ArUco ids `4k … 4k+3` anticlockwise seen from above, 20 cm markers, 10 cm from the
//! centre: print the markers with any ArUco generator), or `--markers FILE` (a marker
//! database: a bundle's, or `markers.json` of an earlier run).

use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use serde::{Deserialize, Serialize};
use waymark_backends::laser::LaserScan;
use waymark_maps::grid::OccupancyGrid;
use waymark_maps::mapping::{Mapper, MappingConfig, MappingStats};
use waymark_maps::pose::Pose2;
use waymark_maps::scan::Scan2;
use waymark_maps::survey::{
    self, CuboidTemplate, FaceObservation, RigGeometry, SurveyConfig, SurveyResult, Transition,
    pose_at,
};

/// One line of `survey.jsonl`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Record {
    /// The first line: what the run needs to be solved again.
    Start {
        /// The cuboids as printed.
        templates: Vec<CuboidTemplate>,
        /// Where the turret and camera sit on the robot.
        rig: RigGeometry,
        /// The markers' dictionary (`DICT_4X4_50`).
        dictionary: String,
        /// The markers' side, metres.
        marker_length_m: f64,
        /// Where the laser sits on the robot: x, y metres, yaw radians.
        base_from_laser: [f64; 3],
        /// The devices, in words.
        devices: String,
    },
    /// A laser scan (stamped on the run's clock when it arrived).
    Scan(ScanRecord),
    /// A face seen by the turret camera.
    Observation(FaceObservation),
    /// A finished "switch marker".
    Transition(Transition),
}

/// A laser scan as recorded: ranges in millimetres, `-1` for no echo, `-2` beyond the
/// scanner's range (JSON has no NaN or infinity).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScanRecord {
    /// Seconds on the run's clock.
    pub stamp_s: f64,
    /// The first (rightmost) beam's direction, radians.
    pub angle_min_rad: f64,
    /// Between neighbouring beams, radians.
    pub angle_increment_rad: f64,
    /// One range per beam.
    pub ranges_mm: Vec<i32>,
}

impl ScanRecord {
    /// The record of `scan` at `stamp_s`.
    pub fn of(scan: &LaserScan, stamp_s: f64) -> Self {
        Self {
            stamp_s,
            angle_min_rad: scan.angle_min_rad,
            angle_increment_rad: scan.angle_increment_rad,
            ranges_mm: scan
                .ranges_m
                .iter()
                .map(|&r| {
                    if r.is_nan() {
                        -1
                    } else if r.is_infinite() {
                        -2
                    } else {
                        (r * 1000.0).round() as i32
                    }
                })
                .collect(),
        }
    }

    fn scan2(&self) -> Scan2 {
        Scan2 {
            angle_min_rad: self.angle_min_rad,
            angle_increment_rad: self.angle_increment_rad,
            ranges_m: self
                .ranges_mm
                .iter()
                .map(|&mm| match mm {
                    -2 => f32::INFINITY,
                    mm if mm < 0 => f32::NAN,
                    mm => mm as f32 / 1000.0,
                })
                .collect(),
        }
    }
}

/// The mapping cuboids of `--cuboids N`: cuboid `k` carries faces `4k … 4k+3`,
/// anticlockwise from its first, `half_depth_m` from the centre.
pub fn standard_cuboids(n: u32, half_depth_m: f64) -> Vec<CuboidTemplate> {
    (0..n)
        .map(|k| CuboidTemplate {
            id: k,
            faces: (0..4)
                .map(|i| (4 * k + i, f64::from(i) * std::f64::consts::FRAC_PI_2))
                .collect(),
            half_depth_m,
        })
        .collect()
}

/// What a recording holds, read back.
#[derive(Clone, Debug, Default)]
pub struct Recording {
    /// The start line (`None` if missing).
    pub start: Option<Record>,
    /// The scans.
    pub scans: Vec<ScanRecord>,
    /// The face observations.
    pub observations: Vec<FaceObservation>,
    /// The switches.
    pub transitions: Vec<Transition>,
    /// Lines that could not be read (a torn last line after a crash), 1-based.
    pub bad_lines: Vec<usize>,
}

impl Recording {
    /// Adds one record.
    pub fn push(&mut self, r: Record) {
        match r {
            Record::Scan(s) => self.scans.push(s),
            Record::Observation(o) => self.observations.push(o),
            Record::Transition(t) => self.transitions.push(t),
            s @ Record::Start { .. } => self.start = Some(s),
        }
    }

    /// Reads `survey.jsonl`.
    pub fn read(path: &Path) -> anyhow::Result<Self> {
        let file = std::fs::File::open(path)
            .with_context(|| format!("cannot read the recording {}", path.display()))?;
        let mut rec = Recording::default();
        for (i, line) in std::io::BufReader::new(file).lines().enumerate() {
            let line =
                line.with_context(|| format!("cannot read the recording {}", path.display()))?;
            if line.trim().is_empty() {
                continue;
            }
            match serde_json::from_str::<Record>(&line) {
                Ok(r) => rec.push(r),
                Err(_) => rec.bad_lines.push(i + 1),
            }
        }
        if rec.start.is_none() {
            bail!(
                "{} is not a survey recording (no start line: `waymark map --survey` writes one)",
                path.display()
            );
        }
        Ok(rec)
    }
}

/// A map built from a recording.
pub struct Built {
    /// The survey: trajectory and marker database.
    pub survey: SurveyResult,
    /// The occupancy grid.
    pub grid: OccupancyGrid,
    /// The mapper's counters.
    pub stats: MappingStats,
    /// Scans skipped for want of a fresh pose.
    pub scans_without_pose: usize,
}

/// Solves the survey of `rec` and integrates its scans (nothing is written).
pub fn build(rec: &Recording, mapping: &MappingConfig) -> anyhow::Result<Built> {
    let Some(Record::Start {
        templates,
        rig,
        dictionary,
        marker_length_m,
        base_from_laser,
        ..
    }) = &rec.start
    else {
        bail!("the recording has no start line");
    };
    if rec.observations.is_empty() {
        bail!(
            "no marker face was seen during the run: point the turret at a cuboid before \
             driving off (the first one seen is the anchor)"
        );
    }
    let cfg = SurveyConfig::default();
    let result = survey::solve(
        templates,
        &rec.observations,
        &rec.transitions,
        rig,
        dictionary,
        *marker_length_m,
        &cfg,
    )
    .context("cannot solve the survey")?;
    let [x, y, yaw] = *base_from_laser;
    let mut mapper = Mapper::new(MappingConfig {
        base_from_laser: waymark_maps::pose::pose2(x, y, yaw),
        ..*mapping
    })?;
    let mut scans_without_pose = 0;
    let trajectory: &[(f64, Pose2)] = &result.trajectory_refined;
    for s in &rec.scans {
        let Some(pose) = pose_at(trajectory, s.stamp_s, cfg.max_gap_s) else {
            scans_without_pose += 1;
            continue;
        };
        if let Err(e) = mapper.integrate(&s.scan2(), &pose, s.stamp_s) {
            tracing::warn!(stamp_s = s.stamp_s, "scan not integrated: {e}");
        }
    }
    Ok(Built {
        grid: mapper.to_occupancy_grid(),
        stats: mapper.stats(),
        survey: result,
        scans_without_pose,
    })
}

/// Writes the map files of `built` into `out` (each atomically), and returns a summary.
pub fn write(built: &Built, rec: &Recording, out: &Path) -> anyhow::Result<String> {
    std::fs::create_dir_all(out)
        .with_context(|| format!("cannot create output folder {}", out.display()))?;
    let png = waymark_pipeline::render::Canvas::of_grid(&built.grid, 800).encode_png()?;
    let yaml = waymark_maps::ros::save_map(&built.grid, out, "map")
        .with_context(|| format!("cannot write the map into {}", out.display()))?;
    crate::files::write_atomic(&out.join("map.png"), &png)?;
    let markers = serde_json::to_vec_pretty(&built.survey.markers_refined)?;
    crate::files::write_atomic(&out.join("markers.json"), &markers)?;
    let traj: Vec<waymark_maps::eval::trajectory::StampedPose> = built
        .survey
        .trajectory_refined
        .iter()
        .map(|&(t_s, pose)| waymark_maps::eval::trajectory::StampedPose { t_s, pose })
        .collect();
    crate::files::write_atomic(
        &out.join("trajectory.csv"),
        waymark_maps::eval::trajectory::format_trajectory_csv(&traj).as_bytes(),
    )?;
    let g = &built.grid;
    Ok(format!(
        "survey: {} observations, {} switches, {} cuboids placed (anchor {}), {} poses\n\
         scans: {} recorded, {} integrated, {} without a fresh pose{}\n\
         map: {}×{} cells of {:.2} m; wrote {}",
        rec.observations.len(),
        rec.transitions.len(),
        built.survey.markers_refined.cuboids.len(),
        built.survey.anchor_cuboid,
        built.survey.trajectory_refined.len(),
        rec.scans.len(),
        built.stats.scans_integrated,
        built.scans_without_pose,
        if rec.bad_lines.is_empty() {
            String::new()
        } else {
            format!("; unreadable lines skipped: {:?}", rec.bad_lines)
        },
        g.width,
        g.height,
        g.resolution,
        yaml.display()
    ))
}

/// Appends records to `survey.jsonl`, one flushed line each, and keeps them.
pub struct RecordingWriter {
    file: std::io::BufWriter<std::fs::File>,
    path: PathBuf,
    /// What was written so far.
    pub rec: Recording,
}

impl RecordingWriter {
    /// Creates `path` (an existing recording is never overwritten: it may be the only
    /// copy of a mapping run).
    pub fn create(path: &Path) -> anyhow::Result<Self> {
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(path)
            .with_context(|| {
                format!(
                    "cannot create the recording {} (an earlier run's is kept: choose another --out)",
                    path.display()
                )
            })?;
        Ok(Self {
            file: std::io::BufWriter::new(file),
            path: path.to_path_buf(),
            rec: Recording::default(),
        })
    }

    /// Appends `r`, flushed to the file.
    pub fn write(&mut self, r: Record) -> anyhow::Result<()> {
        serde_json::to_writer(&mut self.file, &r)?;
        self.file.write_all(b"\n")?;
        self.file
            .flush()
            .with_context(|| format!("cannot write the recording {}", self.path.display()))?;
        self.rec.push(r);
        Ok(())
    }

    /// Flushes and syncs the file; what was written.
    pub fn finish(mut self) -> anyhow::Result<Recording> {
        self.file.flush()?;
        self.file
            .get_ref()
            .sync_all()
            .with_context(|| format!("cannot sync the recording {}", self.path.display()))?;
        Ok(self.rec)
    }
}

/// The operator's commands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Command {
    /// "switch marker".
    Switch,
    /// End the run.
    End,
}

/// The operator's lines on standard input: empty (Enter) or `s` switch, `q` ends; the
/// end of input ends.
pub fn stdin_commands() -> anyhow::Result<mpsc::Receiver<Command>> {
    let (tx, rx) = mpsc::channel();
    std::thread::Builder::new()
        .name("operator".into())
        .spawn(move || {
            for line in std::io::stdin().lock().lines() {
                let Ok(line) = line else { break };
                let c = match line.trim() {
                    "" | "s" | "switch" => Command::Switch,
                    "q" | "quit" | "end" => Command::End,
                    other => {
                        eprintln!("unknown command {other:?}: Enter switches marker, q ends");
                        continue;
                    }
                };
                if tx.send(c).is_err() || c == Command::End {
                    return;
                }
            }
            let _ = tx.send(Command::End);
        })
        .context("cannot start reading the operator's commands")?;
    Ok(rx)
}

/// The laser thread's scans (with the run's time each arrived at) and its handle, which
/// returns the number of laser errors.
pub type LaserFeed = (
    mpsc::Receiver<(f64, LaserScan)>,
    std::thread::JoinHandle<u64>,
);

/// The laser on its own thread: each scan with the run's time it arrived at (`pace`: a
/// pause after each, for a simulated scanner). A scanner that fails is reconnected every
/// second; the thread ends when `stop` is set.
pub fn laser_thread(
    mut laser: Box<dyn waymark_backends::laser::Laser>,
    origin: Instant,
    stop: Arc<AtomicBool>,
    pace: Option<Duration>,
) -> anyhow::Result<LaserFeed> {
    let (tx, rx) = mpsc::channel();
    let handle = std::thread::Builder::new()
        .name("laser".into())
        .spawn(move || {
            let mut errors = 0u64;
            let mut last_try = Instant::now() - Duration::from_secs(2);
            while !stop.load(Ordering::SeqCst) {
                match laser.scan() {
                    Ok(s) => {
                        if tx.send((origin.elapsed().as_secs_f64(), s)).is_err() {
                            break;
                        }
                        // A simulated scanner answers at once: keep a real one's rate.
                        if let Some(p) = pace {
                            std::thread::sleep(p);
                        }
                    }
                    Err(e) => {
                        errors += 1;
                        tracing::warn!("laser: {e}");
                        if last_try.elapsed() >= Duration::from_secs(1) {
                            last_try = Instant::now();
                            if let Err(e) = laser.reconnect() {
                                tracing::debug!("laser not back yet: {e}");
                            }
                        } else {
                            std::thread::sleep(Duration::from_millis(50));
                        }
                    }
                }
            }
            errors
        })
        .context("cannot start the laser thread")?;
    Ok((rx, handle))
}

/// What the live run needs besides the configuration.
#[derive(Clone, Debug)]
pub struct LiveOptions {
    /// The laser.
    pub laser: waymark_backends::laser::LaserConfig,
    /// The cuboids.
    pub templates: Vec<CuboidTemplate>,
    /// Their markers' dictionary and side.
    pub dictionary: String,
    /// The markers' side, metres.
    pub marker_length_m: f64,
    /// Where the recording and the maps go.
    pub out: PathBuf,
    /// The mapping settings.
    pub mapping: MappingConfig,
}

/// The live run (see the module docs): records until the operator ends it or `stop` is
/// set, then builds and writes the map. `sim` is the simulated world when the
/// configuration's devices are simulated (the robot then stands where the world's body
/// is; the hardware-in-the-loop test drives it).
#[cfg(feature = "opencv")]
pub fn run_live(
    cfg: &crate::config::Config,
    opts: &LiveOptions,
    commands: &mpsc::Receiver<Command>,
    stop: &Arc<AtomicBool>,
    sim: Option<&waymark_backends::sim::SimContext>,
) -> anyhow::Result<String> {
    use waymark_backends::OpenContext;
    use waymark_backends::localizer::LocalizerConfig;
    use waymark_backends::survey_rig::{SurveyEvent, SurveyRig};

    let LocalizerConfig::Aruco(aruco) = &cfg.localizer else {
        bail!(
            "--survey needs the turret camera: set [localizer] backend = \"aruco\" with its \
             camera and turret in the configuration (see packaging/etc/waymark.toml)"
        );
    };
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("cannot create output folder {}", opts.out.display()))?;
    let rig_geometry = RigGeometry::default();
    let ctx = OpenContext {
        sim,
        markers: None,
        rig: rig_geometry,
    };
    let laser = opts
        .laser
        .open(&ctx)
        .context("cannot open the laser scanner")?;
    let base_from_laser = match &opts.laser {
        waymark_backends::laser::LaserConfig::Sim(c) => c.base_from_laser(),
        _ => waymark_maps::pose::pose2(0.0, 0.0, 0.0),
    };
    let devices = format!("laser {}; {}", laser.name(), cfg.localizer.describe());
    let dictionary = opts
        .dictionary
        .parse()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut rig = SurveyRig::open(
        aruco,
        dictionary,
        opts.marker_length_m,
        &opts.templates,
        &ctx,
    )
    .context("cannot open the turret camera")?;
    let path = opts.out.join("survey.jsonl");
    let mut writer = RecordingWriter::create(&path)?;
    writer.write(Record::Start {
        templates: opts.templates.clone(),
        rig: rig_geometry,
        dictionary: opts.dictionary.clone(),
        marker_length_m: opts.marker_length_m,
        base_from_laser: [
            base_from_laser.translation.x,
            base_from_laser.translation.y,
            base_from_laser.rotation.angle(),
        ],
        devices: devices.clone(),
    })?;
    let origin = Instant::now();
    let laser_stop = Arc::new(AtomicBool::new(false));
    let pace = sim.map(|_| Duration::from_millis(100));
    let (scans, laser_handle) = laser_thread(laser, origin, Arc::clone(&laser_stop), pace)?;
    crate::outln!(
        "mapping with {devices}; recording to {}\nEnter: switch marker (hold the robot still) · q: end",
        path.display()
    )?;
    let mut last_status = Instant::now();
    let mut seen_frames = 0usize;
    let result = (|| -> anyhow::Result<()> {
        loop {
            if stop.load(Ordering::SeqCst) {
                break;
            }
            let now = origin.elapsed().as_secs_f64();
            match commands.try_recv() {
                Ok(Command::Switch) => {
                    if rig.reference().is_none() {
                        crate::outln!("no cuboid in view yet: point the robot at one first")?;
                    } else if rig.switching() {
                        crate::outln!("a switch is under way")?;
                    } else {
                        crate::outln!("switching marker: hold the robot still")?;
                        rig.switch_marker(now);
                    }
                }
                Ok(Command::End) | Err(mpsc::TryRecvError::Disconnected) => break,
                Err(mpsc::TryRecvError::Empty) => {}
            }
            if let Some(sim) = sim {
                let mut b = sim.body.get();
                b.stamp_s = now;
                sim.body.set(b);
            }
            if let Some(step) = rig.step(now).context("the turret camera failed")? {
                seen_frames += usize::from(!step.observations.is_empty());
                for o in step.observations {
                    writer.write(Record::Observation(o))?;
                }
                match step.event {
                    Some(SurveyEvent::Anchored { cuboid }) => {
                        crate::outln!("cuboid {cuboid} in view: the anchor")?;
                    }
                    Some(SurveyEvent::Switched(t)) => {
                        crate::outln!(
                            "switched from cuboid {} to {} ({:.1} s): drive on",
                            t.from_cuboid,
                            t.to_cuboid,
                            t.end_s - t.start_s
                        )?;
                        writer.write(Record::Transition(t))?;
                    }
                    Some(SurveyEvent::SwitchFailed { cuboid }) => {
                        crate::outln!(
                            "no other cuboid found: still on cuboid {cuboid}; drive nearer to the next one and switch again"
                        )?;
                    }
                    None => {}
                }
            }
            while let Ok((t, s)) = scans.try_recv() {
                writer.write(Record::Scan(ScanRecord::of(&s, t)))?;
            }
            if last_status.elapsed() >= Duration::from_secs(5) {
                last_status = Instant::now();
                tracing::info!(
                    scans = writer.rec.scans.len(),
                    observations = writer.rec.observations.len(),
                    reference = ?rig.reference(),
                    "recording"
                );
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(())
    })();
    laser_stop.store(true, Ordering::SeqCst);
    let laser_errors = laser_handle.join().unwrap_or(0);
    while let Ok((t, s)) = scans.try_recv() {
        writer.write(Record::Scan(ScanRecord::of(&s, t)))?;
    }
    if let Err(e) = rig.park() {
        tracing::warn!("cannot park the turret: {e}");
    }
    let rec = writer.finish()?;
    result?;
    crate::outln!(
        "recorded {:.1} s: {} scans ({laser_errors} laser errors), {} face observations in {seen_frames} frames, {} switches",
        origin.elapsed().as_secs_f64(),
        rec.scans.len(),
        rec.observations.len(),
        rec.transitions.len()
    )?;
    let built = build(&rec, &opts.mapping).with_context(|| {
        format!(
            "the recording is kept in {}; rebuild with `waymark map --recording` once fixed",
            path.display()
        )
    })?;
    write(&built, &rec, &opts.out)
}
