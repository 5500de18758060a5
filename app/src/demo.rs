//! `waymark demo`: the whole navigation loop on the simulated building.
//!
//! The loop runs on a simulated clock in fixed steps. Each step: the walker moves, the
//! localizer is polled, the dialog gets `Pose`/`PoseLost`/`Tick` events and any words
//! the (scripted or typed) wearer said, and every action the dialog returns is executed:
//! `Say` is phrased into English, written to the transcript and obeyed by the walker as
//! a person would (turn until "Stop.", walk after "Go straight"); `Plan` runs the planner
//! and feeds the route back; `PointTurret` is logged (the sim localizer needs no turret).

use std::collections::VecDeque;
use std::io::BufRead;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use clap::Args;
use nalgebra::Point2;
use waymark_backends::localizer::{Blackout, Localizer, LocalizerConfig, LocalizerStatus};
use waymark_backends::sim::building::{SimBuilding, demo_building};
use waymark_backends::sim::walker::{Walker, WalkerCommand};
use waymark_backends::sim::world::{SharedBody, SimContext};
use waymark_maps::graph::PathGraph;
use waymark_maps::planner::Planner;
use waymark_maps::pose::{Pose2, pose2, position};
use waymark_maps::route::{PlanError, Route};
use waymark_maps::skeleton;
use waymark_voice::dialog::{Action, Dialog, Event, PlannedRoute};
use waymark_voice::prompt::{Motion, Prompt};

use crate::config::Config;
use crate::render::{Canvas, colour};

/// The conversation `waymark demo` runs when no `--say` is given.
pub const DEFAULT_SCRIPT: [&str; 4] = [
    "take me to room one oh four",
    "yes",
    "@10 repeat",
    "@27 where am I",
];

/// Where the default demo starts: at the south end of the cross corridor, facing north,
/// so that the walk to room 104 turns at the intersection (`x,y,heading°`).
pub const DEFAULT_START: &str = "21.075,-10.5,90";

/// Arguments of `waymark demo`.
#[derive(Args, Debug, Clone)]
pub struct DemoArgs {
    /// Type what the wearer says, live (the simulation then runs in real time).
    #[arg(long)]
    pub interactive: bool,
    /// What the simulated wearer says, in order, each when the system waits for an
    /// answer; `@SECONDS TEXT` says TEXT at that simulated time instead. Repeatable.
    /// Default: "take me to room one oh four", "yes", "@10 repeat", "@27 where am I".
    #[arg(long = "say", value_name = "TEXT")]
    pub say: Vec<String>,
    /// A stretch of simulated time in which the camera sees no marker, `START:END` in
    /// seconds (default 17:20, to show that guidance pauses). `none` disables it.
    #[arg(long, default_value = "17:20")]
    pub blackout: String,
    /// Where the wearer starts, `X,Y,HEADING` in metres and degrees (heading 0 = east,
    /// 90 = north). Default: the south end of the cross corridor, facing north.
    #[arg(long, default_value = DEFAULT_START, allow_hyphen_values = true)]
    pub start: String,
    /// Folder for demo.png and transcript.txt.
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
            start: DEFAULT_START.to_string(),
            out: PathBuf::from("demo-out"),
            max_time_s: 300.0,
            seed: 1,
        }
    }
}

/// Who spoke a transcript line.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Speaker {
    /// waymark's voice.
    System,
    /// The wearer.
    Wearer,
    /// A note from the simulation (not spoken), e.g. the localizer losing the marker.
    Note,
}

/// One line of the transcript.
#[derive(Clone, Debug, PartialEq)]
pub struct Line {
    /// Simulated time, seconds.
    pub t_s: f64,
    /// Who.
    pub speaker: Speaker,
    /// What.
    pub text: String,
}

impl std::fmt::Display for Line {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let who = match self.speaker {
            Speaker::System => "waymark",
            Speaker::Wearer => "wearer ",
            Speaker::Note => "  (sim)",
        };
        write!(f, "[{:6.1} s] {who}: {}", self.t_s, self.text)
    }
}

/// What happened in a demo run.
#[derive(Debug)]
pub struct Outcome {
    /// Every line said, heard or noted.
    pub transcript: Vec<Line>,
    /// Every prompt the dialog issued, with its time and whether the newest pose the
    /// dialog had been given was fresh (younger than the staleness limit) at that moment.
    pub prompts: Vec<(f64, Prompt, bool)>,
    /// True when the dialog announced arrival.
    pub arrived: bool,
    /// The destination of the last route, if any.
    pub destination_id: Option<String>,
    /// Distance from the wearer's true position to that destination's goal at the end.
    pub final_distance_m: Option<f64>,
    /// Simulated time at the end, seconds.
    pub duration_s: f64,
    /// Length of the walked track, metres.
    pub walked_m: f64,
    /// How often the walker bumped into a wall.
    pub bumps: u32,
    /// The last route.
    pub route: Option<Route>,
    /// The walked track (true poses).
    pub track: Vec<Pose2>,
}

/// Where the wearer's words come from.
enum Wearer {
    /// A script: answers given in order when asked, and timed lines.
    Script {
        answers: VecDeque<String>,
        timed: Vec<(f64, String)>,
        due: Option<(f64, String)>,
    },
    /// Lines typed on stdin, read by a named thread; `closed` at end of input.
    Typed {
        rx: mpsc::Receiver<String>,
        closed: bool,
    },
}

impl Wearer {
    fn script(lines: &[String]) -> anyhow::Result<Self> {
        let mut answers = VecDeque::new();
        let mut timed = Vec::new();
        for l in lines {
            if let Some(rest) = l.strip_prefix('@') {
                let (t, text) = rest
                    .split_once(' ')
                    .with_context(|| format!("a timed line is `@SECONDS TEXT`, got `{l}`"))?;
                let t: f64 = t
                    .parse()
                    .with_context(|| format!("`{t}` is not a number of seconds in `{l}`"))?;
                timed.push((t, text.trim().to_string()));
            } else {
                answers.push_back(l.trim().to_string());
            }
        }
        timed.sort_by(|a, b| b.0.total_cmp(&a.0)); // pop from the end: earliest last
        Ok(Wearer::Script {
            answers,
            timed,
            due: None,
        })
    }

    /// Called after the system asked something: a scripted wearer answers after a pause.
    fn asked(&mut self, now_s: f64) {
        if let Wearer::Script { answers, due, .. } = self
            && due.is_none()
            && let Some(a) = answers.pop_front()
        {
            *due = Some((now_s + 1.5, a));
        }
    }

    /// Words said by time `now_s`.
    fn poll(&mut self, now_s: f64) -> Vec<String> {
        let mut out = Vec::new();
        match self {
            Wearer::Script { timed, due, .. } => {
                if let Some((t, _)) = due
                    && *t <= now_s
                    && let Some((_, text)) = due.take()
                {
                    out.push(text);
                }
                while timed.last().is_some_and(|(t, _)| *t <= now_s) {
                    if let Some((_, text)) = timed.pop() {
                        out.push(text);
                    }
                }
            }
            Wearer::Typed { rx, closed } => loop {
                match rx.try_recv() {
                    Ok(line) => out.push(line),
                    Err(mpsc::TryRecvError::Empty) => break,
                    Err(mpsc::TryRecvError::Disconnected) => {
                        *closed = true;
                        break;
                    }
                }
            },
        }
        out
    }
}

/// The assembled simulation: building, planner, dialog, walker and localizer.
pub struct Simulation {
    building: SimBuilding,
    graph: PathGraph,
    planner: Planner,
    dialog: Dialog,
    walker: Walker,
    localizer: Box<dyn Localizer>,
    stale_after_s: f64,
    now_s: f64,
    last_pose_stamp_s: Option<f64>,
    tracking: bool,
    outcome: Outcome,
}

/// The simulation step, seconds.
pub const DT_S: f64 = 0.05;

impl Simulation {
    /// Builds the simulation of the demo building from the configuration.
    pub fn new(cfg: &Config, args: &DemoArgs) -> anyhow::Result<Simulation> {
        let building = demo_building();
        let (clearance, graph) = skeleton::path_graph(&building.grid, &cfg.skeleton);
        let planner = Planner::with_config(&building.grid, &graph, Some(&clearance), cfg.planner);
        let start = parse_start(&args.start)?;
        let world = Arc::new(building.world());
        if !world.is_free(position(&start)) {
            bail!(
                "the start ({:.2}, {:.2}) is not in a walkable part of the demo building; \
                 the corridors span x 0..48 m at y 0..2.15 m, and x 20..22.15 m at y -12..14 m",
                start.translation.x,
                start.translation.y
            );
        }
        let sim = SimContext {
            world,
            body: SharedBody::new(start, 0.0),
        };
        let mut walker_cfg = cfg.walker.clone();
        walker_cfg.seed = walker_cfg.seed.wrapping_add(args.seed);
        let walker = Walker::new(sim.world.clone(), sim.body.clone(), walker_cfg);
        let mut loc_cfg = cfg.localizer.clone();
        if let LocalizerConfig::Sim(c) = &mut loc_cfg {
            c.seed = c.seed.wrapping_add(args.seed);
            if let Some(b) = parse_blackout(&args.blackout)? {
                c.blackouts.push(b);
            }
        }
        let localizer = loc_cfg
            .open(&waymark_backends::OpenContext::sim(&sim))
            .context("cannot start the localizer")?;
        let dialog = Dialog::new(building.destinations.clone(), cfg.dialog.clone());
        Ok(Simulation {
            graph,
            planner,
            dialog,
            walker,
            localizer,
            stale_after_s: cfg.dialog.stale_after_s,
            now_s: 0.0,
            last_pose_stamp_s: None,
            tracking: false,
            outcome: Outcome {
                transcript: Vec::new(),
                prompts: Vec::new(),
                arrived: false,
                destination_id: None,
                final_distance_m: None,
                duration_s: 0.0,
                walked_m: 0.0,
                bumps: 0,
                route: None,
                track: Vec::new(),
            },
            building,
        })
    }

    /// Adds a line to the transcript (and prints it when `live`).
    pub fn note(&mut self, speaker: Speaker, text: String, live: bool) {
        let line = Line {
            t_s: self.now_s,
            speaker,
            text,
        };
        if live {
            println!("{line}");
        }
        self.outcome.transcript.push(line);
    }

    /// Executes the dialog's actions, and the events they cause, until none are left.
    /// Prompts are said (and obeyed) at once.
    fn execute(&mut self, actions: Vec<Action>, wearer: &mut Wearer, live: bool) {
        let mut queue: VecDeque<Action> = actions.into();
        while let Some(action) = queue.pop_front() {
            match action {
                Action::Say(prompt) => {
                    let text = self.phrase(&prompt);
                    self.record_prompt(&prompt);
                    self.note(Speaker::System, text, live);
                    self.obey(&prompt);
                    if prompt.expects_answer() {
                        wearer.asked(self.now_s);
                    }
                }
                other => queue.extend(self.act(other)),
            }
        }
    }

    /// The current simulated time, seconds.
    pub fn now_s(&self) -> f64 {
        self.now_s
    }

    /// Starts the conversation.
    pub fn start(&mut self) -> Vec<Action> {
        self.dialog.handle(Event::Start)
    }

    /// The wearer said something.
    pub fn hear(&mut self, text: String, confidence: f32) -> Vec<Action> {
        self.dialog.handle(Event::Heard { text, confidence })
    }

    /// The clock ticked.
    pub fn tick(&mut self) -> Vec<Action> {
        self.dialog.handle(Event::Tick(self.now_s))
    }

    /// A prompt in English.
    pub fn phrase(&self, prompt: &Prompt) -> String {
        self.dialog.phraser().say(prompt)
    }

    /// True when the newest pose is younger than the staleness limit.
    pub fn pose_fresh(&self) -> bool {
        self.last_pose_stamp_s
            .is_some_and(|s| self.now_s - s <= self.stale_after_s)
    }

    /// Notes that `prompt` is being said now, and whether the newest pose was fresh.
    pub fn record_prompt(&mut self, prompt: &Prompt) {
        let fresh = self.pose_fresh();
        self.outcome
            .prompts
            .push((self.now_s, prompt.clone(), fresh));
    }

    /// The walker does what `prompt` tells it (when it is heard).
    pub fn obey(&mut self, prompt: &Prompt) {
        if let Some(m) = prompt.motion() {
            self.walker.command(walker_command(m), self.now_s);
        }
        if prompt.is_arrival() {
            self.outcome.arrived = true;
        }
    }

    /// The transcript so far (notes, and lines said or heard in the demo's own loop).
    pub fn transcript(&self) -> &[Line] {
        &self.outcome.transcript
    }

    /// True once arrival was announced.
    pub fn arrived(&self) -> bool {
        self.outcome.arrived
    }

    /// Executes an action other than `Say`; returns the dialog's answer to it.
    pub fn act(&mut self, action: Action) -> Vec<Action> {
        match action {
            Action::Say(prompt) => vec![Action::Say(prompt)],
            Action::Plan { from, goals } => {
                let result = self.plan_nearest(&from, &goals);
                if let Ok(p) = &result {
                    self.outcome.destination_id = Some(p.destination_id.clone());
                    self.outcome.route = Some(p.route.clone());
                }
                self.dialog.handle(Event::Route(result))
            }
            Action::PointTurret(request) => {
                tracing::info!(
                    ?request,
                    "turret request (the sim localizer needs no turret)"
                );
                Vec::new()
            }
            Action::Finished => Vec::new(),
        }
    }

    /// The destinations of the simulated building.
    pub fn destinations(&self) -> &[waymark_maps::destination::Destination] {
        &self.building.destinations
    }

    /// Plans to every goal and answers with the nearest by walking distance.
    fn plan_nearest(&self, from: &Pose2, goals: &[String]) -> Result<PlannedRoute, PlanError> {
        let start = position(from);
        let mut best: Option<PlannedRoute> = None;
        let mut first_err = None;
        for id in goals {
            let Some(dest) = self.building.destinations.iter().find(|d| &d.id == id) else {
                continue;
            };
            match self.planner.plan(start, dest.goal()) {
                Ok(route) => {
                    if best
                        .as_ref()
                        .is_none_or(|b| route.length_m < b.route.length_m)
                    {
                        best = Some(PlannedRoute {
                            destination_id: id.clone(),
                            route,
                        });
                    }
                }
                Err(e) => {
                    first_err.get_or_insert(e);
                }
            }
        }
        best.ok_or(first_err.unwrap_or(PlanError::Unreachable))
    }

    /// Advances the world one step: the walker moves, the localizer is polled and its
    /// news given to the dialog. Returns the dialog's actions.
    pub fn advance(&mut self, dt_s: f64, live: bool) -> anyhow::Result<Vec<Action>> {
        self.now_s += dt_s;
        self.walker.step(dt_s, self.now_s);
        let mut actions = Vec::new();
        match self
            .localizer
            .poll(self.now_s)
            .context("the localizer failed")?
        {
            Some(est) => {
                if !self.tracking {
                    self.tracking = true;
                    self.note(Speaker::Note, "marker in view".to_string(), live);
                }
                self.last_pose_stamp_s = Some(est.stamp_s);
                actions.extend(self.dialog.handle(Event::Pose(est)));
            }
            None => {
                if self.tracking
                    && matches!(self.localizer.status(), LocalizerStatus::Searching { .. })
                {
                    self.tracking = false;
                    self.note(Speaker::Note, "no marker in view".to_string(), live);
                    actions.extend(self.dialog.handle(Event::PoseLost));
                }
            }
        }
        Ok(actions)
    }

    /// One simulation step.
    fn step(&mut self, wearer: &mut Wearer, live: bool) -> anyhow::Result<()> {
        let actions = self.advance(DT_S, live)?;
        self.execute(actions, wearer, live);
        for text in wearer.poll(self.now_s) {
            self.note(Speaker::Wearer, text.clone(), live);
            let actions = self.hear(text, 1.0);
            self.execute(actions, wearer, live);
        }
        let actions = self.tick();
        self.execute(actions, wearer, live);
        Ok(())
    }

    /// Ends the run: the outcome, the building and the path graph.
    pub fn finish(mut self) -> (Outcome, SimBuilding, PathGraph) {
        let track: Vec<Pose2> = self.walker.track().iter().map(|p| p.pose).collect();
        self.outcome.walked_m = track
            .windows(2)
            .map(|w| (position(&w[1]) - position(&w[0])).norm())
            .sum();
        self.outcome.bumps = self.walker.bumps();
        self.outcome.duration_s = self.now_s;
        let here: Point2<f64> = position(&self.walker.pose());
        self.outcome.final_distance_m = self
            .outcome
            .destination_id
            .as_ref()
            .and_then(|id| self.building.destination(id))
            .map(|d| (d.goal() - here).norm());
        self.outcome.track = track;
        (self.outcome, self.building, self.graph)
    }
}

fn walker_command(m: Motion) -> WalkerCommand {
    match m {
        Motion::TurnLeft => WalkerCommand::TurnLeft,
        Motion::TurnRight => WalkerCommand::TurnRight,
        Motion::Walk => WalkerCommand::Walk,
        Motion::Halt => WalkerCommand::Halt,
    }
}

fn parse_start(s: &str) -> anyhow::Result<Pose2> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let [x, y, h] = parts.as_slice() else {
        bail!("--start is X,Y,HEADING in metres and degrees, got `{s}`");
    };
    let num = |v: &str| -> anyhow::Result<f64> {
        let n: f64 = v
            .parse()
            .with_context(|| format!("`{v}` in --start `{s}` is not a number"))?;
        if !n.is_finite() {
            bail!("`{v}` in --start `{s}` is not a finite number");
        }
        Ok(n)
    };
    Ok(pose2(num(x)?, num(y)?, num(h)?.to_radians()))
}

fn parse_blackout(s: &str) -> anyhow::Result<Option<Blackout>> {
    if s.eq_ignore_ascii_case("none") || s.is_empty() {
        return Ok(None);
    }
    let (a, b) = s
        .split_once(':')
        .with_context(|| format!("--blackout is START:END in seconds or `none`, got `{s}`"))?;
    let start_s: f64 = a
        .trim()
        .parse()
        .with_context(|| format!("--blackout start `{a}` is not a number"))?;
    let end_s: f64 = b
        .trim()
        .parse()
        .with_context(|| format!("--blackout end `{b}` is not a number"))?;
    if !(start_s.is_finite() && end_s.is_finite() && start_s < end_s) {
        bail!("--blackout needs START < END, got `{s}`");
    }
    Ok(Some(Blackout { start_s, end_s }))
}

/// Runs a scripted demo to its end without printing; used by `run` and by tests.
pub fn simulate(
    cfg: &Config,
    args: &DemoArgs,
) -> anyhow::Result<(Outcome, SimBuilding, PathGraph)> {
    let script: Vec<String> = if args.say.is_empty() {
        DEFAULT_SCRIPT.iter().map(|s| s.to_string()).collect()
    } else {
        args.say.clone()
    };
    let mut wearer = Wearer::script(&script)?;
    let mut sim = Simulation::new(cfg, args)?;
    let actions = sim.dialog.handle(Event::Start);
    sim.execute(actions, &mut wearer, false);
    while sim.now_s < args.max_time_s && !sim.outcome.arrived {
        sim.step(&mut wearer, false)?;
    }
    Ok(sim.finish())
}

/// Runs `waymark demo`.
pub fn run(cfg: &Config, args: &DemoArgs) -> anyhow::Result<()> {
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create output folder {}", args.out.display()))?;
    let (outcome, building, graph) = if args.interactive {
        interactive(cfg, args)?
    } else {
        let started = Instant::now();
        let r = simulate(cfg, args)?;
        for line in &r.0.transcript {
            println!("{line}");
        }
        tracing::info!(
            wall_ms = started.elapsed().as_millis() as u64,
            "simulation finished"
        );
        r
    };

    let transcript: String = outcome
        .transcript
        .iter()
        .map(|l| format!("{l}\n"))
        .collect();
    crate::plan::write_atomic(&args.out.join("transcript.txt"), transcript.as_bytes())?;
    let png = args.out.join("demo.png");
    save_picture(&png, &outcome, &building, &graph)?;

    println!();
    match (&outcome.destination_id, outcome.final_distance_m) {
        (Some(id), Some(d)) if outcome.arrived => println!(
            "arrived at {id} after {:.1} s: walked {:.1} m, ended {:.2} m from the goal, {} bump{}",
            outcome.duration_s,
            outcome.walked_m,
            d,
            outcome.bumps,
            if outcome.bumps == 1 { "" } else { "s" }
        ),
        _ if args.interactive => {
            println!("ended after {:.0} s of simulated time", outcome.duration_s)
        }
        _ => println!(
            "did not arrive within {:.0} s of simulated time",
            outcome.duration_s
        ),
    }
    println!(
        "wrote {} and {}",
        png.display(),
        args.out.join("transcript.txt").display()
    );
    if !outcome.arrived && !args.interactive {
        bail!("the simulated walk did not reach its destination");
    }
    Ok(())
}

/// Draws the map, path graph, markers, route, walked track and destinations to `png`.
pub fn save_picture(
    png: &std::path::Path,
    outcome: &Outcome,
    building: &SimBuilding,
    graph: &PathGraph,
) -> anyhow::Result<()> {
    let mut canvas = Canvas::of_grid(&building.grid, 1400);
    canvas.graph(graph);
    canvas.markers(&building.markers);
    if let Some(route) = &outcome.route {
        canvas.polyline(&route.waypoints, canvas.route_width(), colour::ROUTE);
    }
    let track: Vec<Point2<f64>> = outcome.track.iter().map(position).collect();
    canvas.polyline(&track, (canvas.route_width() * 0.6).max(1.0), colour::TRACK);
    for d in &building.destinations {
        canvas.disc(d.position, canvas.point_radius(), colour::DESTINATION);
    }
    canvas.save_png(png)
}

/// The interactive demo: lines typed on stdin are what the wearer says; the simulation
/// runs in real time until end of input or `quit`.
fn interactive(cfg: &Config, args: &DemoArgs) -> anyhow::Result<(Outcome, SimBuilding, PathGraph)> {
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
    println!(
        "You are the wearer. Type what you say (e.g. \"take me to room 104\"), `quit` to end."
    );
    let mut wearer = Wearer::Typed { rx, closed: false };
    let mut sim = Simulation::new(cfg, args)?;
    let actions = sim.dialog.handle(Event::Start);
    sim.execute(actions, &mut wearer, true);
    let started = Instant::now();
    loop {
        sim.step(&mut wearer, true)?;
        if let Wearer::Typed { closed: true, .. } = &wearer {
            break;
        }
        let target = Duration::from_secs_f64(sim.now_s);
        if let Some(wait) = target.checked_sub(started.elapsed()) {
            std::thread::sleep(wait);
        }
    }
    Ok(sim.finish())
}
