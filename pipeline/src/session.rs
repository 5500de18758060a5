//! **Guide a person**: the navigation session for one map bundle.
//!
//! A [`NavigationSession`] owns everything between what the wearer's devices report and
//! what the wearer hears: the dialog (`waymark_voice::dialog`, a pure state machine), the
//! planner over the bundle's path graph, the prompt queue (safety first, barge-in) and the
//! phrasing. It is driven by timestamped [`Input`]s — the start, recognised speech, poses,
//! lost poses and clock ticks — and answers with [`Output`]s: what to start saying, what
//! to cut off, what will never be said (and why), where to point the turret, the route.
//!
//! It has no clock, no devices and no I/O: every input carries the caller's time, so the
//! same session runs on a simulated clock in tests and `waymark demo`, on the audio clock
//! in `waymark guide`, and on the wall clock on the rig. [`crate::drive`] is the one loop
//! that feeds it.
//!
//! **Safety.** The dialog never produces a movement prompt from a stale or lost pose; the
//! session adds the second half: a prompt that needs a fresh pose (a movement prompt,
//! "Marker found.") and waited in the queue while the pose went stale is dropped when its
//! turn comes, never said. A pose stamped after the input's time is not fresh.
//!
//! **Every prompt is accounted for.** Each prompt the dialog issues is either said
//! ([`Output::Say`]) or reported as [`Output::Dropped`] with its reason.

use std::collections::HashMap;

use waymark_maps::bundle::MapBundle;
use waymark_maps::destination::Destination;
use waymark_maps::planner::{Planner, PlannerConfig};
use waymark_maps::pose::{Pose2, PoseEstimate, position};
use waymark_maps::route::{PlanError, Route};
use waymark_voice::dialog::{
    Action, Dialog, DialogConfig, Event, PlannedRoute, State, TurretRequest,
};
use waymark_voice::prompt::Prompt;
use waymark_voice::speech::queue::{DropReason, Playback, PromptQueue, QueueConfig};

/// Settings of a session (the `[dialog]`, `[guidance]`, `[planner]` and `[voice.queue]`
/// sections of the configuration).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SessionConfig {
    /// The dialog: units, verbosity, time limits, guidance tolerances.
    pub dialog: DialogConfig,
    /// The planner.
    pub planner: PlannerConfig,
    /// The prompt queue.
    pub queue: QueueConfig,
}

/// Something that happened, with the caller's time given to [`NavigationSession::handle`].
#[derive(Clone, Debug, PartialEq)]
pub enum Input {
    /// Start the conversation ("Where would you like to go?").
    Start,
    /// The recognizer decided on an utterance (a rejected one has confidence 0).
    Heard {
        /// The transcript.
        text: String,
        /// The recognizer's confidence in `[0, 1]`.
        confidence: f32,
    },
    /// The localizer measured a pose.
    Pose(PoseEstimate),
    /// The localizer lost every marker.
    PoseLost,
    /// A device of the rig stopped working or works again (said once each way; no
    /// movement prompt meanwhile).
    Device {
        /// The device.
        device: waymark_voice::prompt::Device,
        /// True when it works again.
        working: bool,
    },
    /// The clock ticked; `speaking` tells whether the speech output is still playing the
    /// prompt last started. The queue decides what to say next only on ticks.
    Tick {
        /// True while the output still plays.
        speaking: bool,
    },
}

/// A prompt to say.
#[derive(Clone, Debug, PartialEq)]
pub struct Utterance {
    /// The words as displayed and logged (`Room 104.`).
    pub text: String,
    /// The words for a synthesizer (numbers as people say them: `room one oh four`).
    pub spoken: String,
    /// The prompt itself: what it asks of the wearer ([`Prompt::motion`]), whether it
    /// expects an answer, whether it is the arrival.
    pub prompt: Prompt,
    /// How fast and loud to say it, as the wearer asked ("speak faster", "louder").
    pub voice: waymark_voice::speech::VoiceAdjust,
}

/// Why a prompt that was playing was cut off.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CutReason {
    /// The wearer said something the dialog acts on over it.
    BargeIn,
    /// A safety prompt ("Stop.") could not wait.
    SafetyFirst,
    /// A newer instruction replaced the one playing.
    Superseded,
}

impl CutReason {
    /// The reason in words.
    pub fn words(self) -> &'static str {
        match self {
            CutReason::BargeIn => "the wearer spoke",
            CutReason::SafetyFirst => "a safety prompt",
            CutReason::Superseded => "a newer instruction",
        }
    }
}

/// What the caller must do (or may show).
#[derive(Clone, Debug, PartialEq)]
pub enum Output {
    /// Start saying this now. When a [`Output::Cut`] comes just before it in the same
    /// answer, stop the output first.
    Say(Utterance),
    /// Stop the speech output now: the prompt playing is cut off.
    Cut {
        /// The words that were playing.
        text: String,
        /// Why.
        reason: CutReason,
    },
    /// A prompt the dialog issued that will never be said.
    Dropped {
        /// Its words.
        text: String,
        /// Why.
        reason: DropReason,
    },
    /// Point the turret (sweep for a marker, or track the one found).
    PointTurret(TurretRequest),
    /// The planner found a route (shown by displays, drawn in pictures).
    Routed(PlannedRoute),
    /// Guidance ended: arrived, cancelled or given up.
    Finished,
}

/// The navigation session of one bundle (see the [module docs](self)).
pub struct NavigationSession {
    dialog: Dialog,
    planner: Planner,
    queue: PromptQueue,
    /// The prompts waiting in the queue, by queue id.
    waiting: HashMap<u64, Prompt>,
    /// The words playing, if a prompt was started and not yet reported finished.
    playing: Option<String>,
    now_s: f64,
}

impl NavigationSession {
    /// A session over the bundle's grid, path graph and destinations.
    pub fn new(bundle: &MapBundle, cfg: &SessionConfig) -> Self {
        let planner = Planner::with_config(&bundle.grid, &bundle.graph, None, cfg.planner);
        Self::with_planner(bundle.destinations.clone(), planner, cfg)
    }

    /// A session with a planner already built (its clearance map computed once).
    pub fn with_planner(
        destinations: Vec<Destination>,
        planner: Planner,
        cfg: &SessionConfig,
    ) -> Self {
        Self {
            dialog: Dialog::new(destinations, cfg.dialog.clone()),
            planner,
            queue: PromptQueue::new(cfg.queue.clone()),
            waiting: HashMap::new(),
            playing: None,
            now_s: 0.0,
        }
    }

    /// The destinations the wearer can ask for.
    pub fn destinations(&self) -> &[Destination] {
        self.dialog.destinations()
    }

    /// Where the conversation is.
    pub fn state(&self) -> &State {
        self.dialog.state()
    }

    /// The dialog (its phraser, its configuration, the guide in use).
    pub fn dialog(&self) -> &Dialog {
        &self.dialog
    }

    /// True while the newest pose may be guided on (the dialog's one rule).
    pub fn pose_is_fresh(&self) -> bool {
        self.dialog.pose_is_fresh()
    }

    /// The words playing now, if any.
    pub fn playing(&self) -> Option<&str> {
        self.playing.as_deref()
    }

    /// The prompt queue (what waits).
    pub fn queue(&self) -> &PromptQueue {
        &self.queue
    }

    /// Handles one input at time `now_s` (seconds on the caller's clock, never
    /// decreasing; an earlier time is taken as the latest one) and returns what to do,
    /// in order.
    pub fn handle(&mut self, now_s: f64, input: Input) -> Vec<Output> {
        if now_s.is_finite() {
            self.now_s = self.now_s.max(now_s);
        }
        let now = self.now_s;
        let mut out = Vec::new();
        // The dialog's clock first, so that what arrives now is judged at now (a pose
        // carries its hand-over time itself).
        if !matches!(input, Input::Pose(_)) {
            let actions = self.dialog.handle(Event::Tick(now));
            self.execute(actions, &mut out);
        }
        match input {
            Input::Start => {
                let actions = self.dialog.handle(Event::Start);
                self.execute(actions, &mut out);
            }
            Input::Heard { text, confidence } => {
                // One threshold: speech the dialog acts on also cuts a prompt off.
                if self.dialog.acts_on(confidence)
                    && self.playing.is_some()
                    && self.queue.barge_in(now)
                    && let Some(text) = self.playing.take()
                {
                    out.push(Output::Cut {
                        text,
                        reason: CutReason::BargeIn,
                    });
                }
                let actions = self.dialog.handle(Event::Heard { text, confidence });
                self.execute(actions, &mut out);
            }
            Input::Pose(p) => {
                let actions = self.dialog.handle(Event::Pose {
                    estimate: p,
                    now_s: now,
                });
                self.execute(actions, &mut out);
            }
            Input::PoseLost => {
                let actions = self.dialog.handle(Event::PoseLost);
                self.execute(actions, &mut out);
            }
            Input::Device { device, working } => {
                let actions = self.dialog.handle(Event::Device { device, working });
                self.execute(actions, &mut out);
            }
            Input::Tick { speaking } => self.speak(speaking, &mut out),
        }
        self.report_dropped(&mut out);
        out
    }

    /// Runs the dialog's actions: prompts into the queue, plans through the planner
    /// (whose answer goes back to the dialog), the rest out.
    fn execute(&mut self, actions: Vec<Action>, out: &mut Vec<Output>) {
        let mut todo: std::collections::VecDeque<Action> = actions.into();
        while let Some(action) = todo.pop_front() {
            match action {
                Action::Say(prompt) => {
                    if matches!(prompt, Prompt::DeviceStopped { .. }) {
                        // The fault's words replace the marker search's, playing or
                        // queued: the pose went stale because the device stopped, and
                        // the wearer should hear that at once.
                        let looking = self.dialog.phraser().say(&Prompt::LookingForMarker);
                        if self.playing.as_deref() == Some(looking.as_str()) {
                            self.queue.yield_current();
                        }
                        self.queue
                            .drop_text(&looking, DropReason::SafetyFirst, self.now_s);
                    }
                    let text = self.dialog.phraser().say(&prompt);
                    let id = self.queue.push(
                        text,
                        prompt.priority(),
                        prompt.is_instruction(),
                        self.now_s,
                    );
                    self.waiting.insert(id, prompt);
                }
                Action::Plan { from, goals } => {
                    let result = self.plan_nearest(&from, &goals);
                    if let Ok(planned) = &result {
                        tracing::debug!(
                            destination = %planned.destination_id,
                            waypoints = ?planned.route.waypoints.iter().map(|p| (p.x, p.y)).collect::<Vec<_>>(),
                            "route planned"
                        );
                        out.push(Output::Routed(planned.clone()));
                    }
                    todo.extend(self.dialog.handle(Event::Route(result)));
                }
                Action::PointTurret(request) => out.push(Output::PointTurret(request)),
                Action::Finished => out.push(Output::Finished),
            }
        }
    }

    /// The queue's turn: starts the next prompt when the output is free (or cuts for a
    /// safety prompt). A prompt that needs a fresh pose is dropped if the pose went stale
    /// while it waited, and the next one is considered at once.
    fn speak(&mut self, speaking: bool, out: &mut Vec<Output>) {
        if !speaking {
            self.playing = None;
        }
        // Each round either starts a prompt (and returns) or drops one; bounded.
        for _ in 0..64 {
            let Some(next) = self.queue.poll(self.now_s, speaking) else {
                return;
            };
            let (cut, queued) = match next {
                Playback::Start(q) => (None, q),
                Playback::CutAndStart(q) => (Some(CutReason::SafetyFirst), q),
                Playback::Supersede(q) => (Some(CutReason::Superseded), q),
            };
            let Some(prompt) = self.waiting.remove(&queued.id) else {
                continue; // not ours (cannot happen: every push is recorded)
            };
            if prompt.needs_fresh_pose() && !self.dialog.pose_is_fresh() {
                self.queue.refuse(queued, DropReason::StalePose, self.now_s);
                self.report_dropped(out);
                continue;
            }
            if let Some(reason) = cut
                && let Some(text) = self.playing.take()
            {
                out.push(Output::Cut { text, reason });
            }
            let spoken = waymark_voice::numbers::speakable(&queued.text);
            self.playing = Some(queued.text.clone());
            out.push(Output::Say(Utterance {
                text: queued.text,
                spoken,
                prompt,
                voice: self.dialog.voice(),
            }));
            return;
        }
    }

    fn report_dropped(&mut self, out: &mut Vec<Output>) {
        for d in self.queue.take_dropped() {
            self.waiting.remove(&d.queued.id);
            out.push(Output::Dropped {
                text: d.queued.text,
                reason: d.reason,
            });
        }
    }

    /// Plans to every goal and answers with the nearest by walking distance.
    fn plan_nearest(&self, from: &Pose2, goals: &[String]) -> Result<PlannedRoute, PlanError> {
        let start = position(from);
        let mut best: Option<(String, Route)> = None;
        let mut first_err = None;
        for id in goals {
            let Some(dest) = self.dialog.destinations().iter().find(|d| &d.id == id) else {
                continue;
            };
            match self.planner.plan(start, dest.goal()) {
                Ok(route) => {
                    if best
                        .as_ref()
                        .is_none_or(|(_, b)| route.length_m < b.length_m)
                    {
                        best = Some((id.clone(), route));
                    }
                }
                Err(e) => {
                    first_err.get_or_insert(e);
                }
            }
        }
        best.map(|(destination_id, route)| PlannedRoute {
            destination_id,
            route,
        })
        .ok_or(first_err.unwrap_or(PlanError::Unreachable))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use waymark_maps::pose::pose2;

    /// The demo building's bundle (grid, path graph, destinations, markers).
    fn demo() -> NavigationSession {
        let b = waymark_backends::sim::building::demo_building();
        let (_, graph) = waymark_maps::skeleton::path_graph(&b.grid, &Default::default());
        let bundle = MapBundle::new(
            waymark_maps::bundle::Provenance {
                created_at: "2026-12-18T00:00:00Z".into(),
                tool_version: "test".into(),
                source: "demo".into(),
                notes: Vec::new(),
            },
            b.grid,
            graph,
            b.destinations,
            b.markers,
        );
        NavigationSession::new(&bundle, &SessionConfig::default())
    }

    fn estimate(x: f64, y: f64, th: f64, t: f64) -> PoseEstimate {
        PoseEstimate {
            world_from_base: pose2(x, y, th),
            stamp_s: t,
            quality: 1.0,
            marker_id: Some(1),
        }
    }

    /// Plays every prompt for `secs_per_prompt`, ticking every 10 ms until `until_s`,
    /// feeding a fixed pose every tick; returns the said and dropped texts with times.
    fn run_until(
        s: &mut NavigationSession,
        from_s: f64,
        until_s: f64,
        pose: Option<(f64, f64, f64)>,
        said: &mut Vec<(f64, String)>,
        dropped: &mut Vec<(String, DropReason)>,
    ) {
        let mut t = from_s;
        let mut ends = f64::NEG_INFINITY;
        while t < until_s {
            t += 0.01;
            if let Some((x, y, th)) = pose {
                for o in s.handle(t, Input::Pose(estimate(x, y, th, t))) {
                    collect(o, t, &mut ends, said, dropped);
                }
            }
            for o in s.handle(t, Input::Tick { speaking: t < ends }) {
                collect(o, t, &mut ends, said, dropped);
            }
        }
    }

    fn collect(
        o: Output,
        t: f64,
        ends: &mut f64,
        said: &mut Vec<(f64, String)>,
        dropped: &mut Vec<(String, DropReason)>,
    ) {
        match o {
            Output::Say(u) => {
                *ends = t + 0.08 * u.text.split_whitespace().count() as f64 + 0.3;
                said.push((t, u.text));
            }
            Output::Dropped { text, reason } => dropped.push((text, reason)),
            _ => {}
        }
    }

    /// The review's defect, end to end: the route summary (and "Marker found.") come in
    /// one batch with the first instruction; all are said, in order.
    #[test]
    fn the_route_summary_and_the_first_instruction_are_both_said() {
        let mut s = demo();
        let (mut said, mut dropped) = (Vec::new(), Vec::new());
        s.handle(0.0, Input::Start);
        run_until(&mut s, 0.0, 3.0, None, &mut said, &mut dropped);
        s.handle(
            3.0,
            Input::Heard {
                text: "take me to room 104".into(),
                confidence: 0.9,
            },
        );
        run_until(&mut s, 3.0, 6.0, None, &mut said, &mut dropped);
        s.handle(
            6.0,
            Input::Heard {
                text: "yes".into(),
                confidence: 0.9,
            },
        );
        // A fresh pose in the main corridor facing east: plan, summary, instruction.
        run_until(
            &mut s,
            6.0,
            12.0,
            Some((3.0, 1.075, 0.0)),
            &mut said,
            &mut dropped,
        );
        let texts: Vec<&str> = said.iter().map(|(_, t)| t.as_str()).collect();
        let summary = texts
            .iter()
            .position(|t| t.starts_with("Room 104 is"))
            .unwrap_or_else(|| panic!("no route summary in {texts:?} (dropped {dropped:?})"));
        let go = texts
            .iter()
            .position(|t| t.starts_with("Go straight"))
            .unwrap_or_else(|| panic!("no instruction in {texts:?}"));
        assert!(summary < go, "{texts:?}");
        assert!(dropped.is_empty(), "{dropped:?}");
    }

    #[test]
    fn marker_found_is_said_before_the_instruction_after_a_loss() {
        let mut s = demo();
        let (mut said, mut dropped) = (Vec::new(), Vec::new());
        s.handle(0.0, Input::Start);
        s.handle(0.5, Input::Pose(estimate(3.0, 1.075, 0.0, 0.5)));
        for (t, w) in [(1.0, "take me to room 104"), (4.0, "yes")] {
            run_until(
                &mut s,
                t - 0.5,
                t,
                Some((3.0, 1.075, 0.0)),
                &mut said,
                &mut dropped,
            );
            s.handle(
                t,
                Input::Heard {
                    text: w.into(),
                    confidence: 0.9,
                },
            );
        }
        run_until(
            &mut s,
            4.0,
            9.0,
            Some((3.0, 1.075, 0.0)),
            &mut said,
            &mut dropped,
        );
        s.handle(9.0, Input::PoseLost);
        run_until(&mut s, 9.0, 12.0, None, &mut said, &mut dropped);
        run_until(
            &mut s,
            12.0,
            16.0,
            Some((3.0, 1.075, 0.0)),
            &mut said,
            &mut dropped,
        );
        let after: Vec<&str> = said
            .iter()
            .filter(|(t, _)| *t >= 12.0)
            .map(|(_, w)| w.as_str())
            .collect();
        assert_eq!(
            after.first(),
            Some(&"Marker found."),
            "{said:?} {dropped:?}"
        );
        assert!(
            after.iter().any(|w| w.starts_with("Go straight")),
            "{after:?}"
        );
    }

    #[test]
    fn speech_below_the_dialogs_threshold_does_not_cut_a_prompt() {
        let mut s = demo();
        s.handle(0.0, Input::Start);
        let out = s.handle(0.01, Input::Tick { speaking: false });
        assert!(matches!(&out[..], [Output::Say(u)] if u.prompt == Prompt::WhereTo));
        // Heard at 0.3 (below the 0.5 the dialog acts on): the question plays on.
        let weak = s.handle(
            0.2,
            Input::Heard {
                text: "yes".into(),
                confidence: 0.3,
            },
        );
        assert!(
            !weak.iter().any(|o| matches!(o, Output::Cut { .. })),
            "{weak:?}"
        );
        let strong = s.handle(
            0.4,
            Input::Heard {
                text: "take me to room 104".into(),
                confidence: 0.6,
            },
        );
        assert!(
            matches!(
                strong.first(),
                Some(Output::Cut {
                    reason: CutReason::BargeIn,
                    ..
                })
            ),
            "{strong:?}"
        );
    }

    #[test]
    fn a_movement_prompt_that_waited_while_the_pose_went_stale_is_never_said() {
        let mut s = demo();
        let (mut said, mut dropped) = (Vec::new(), Vec::new());
        s.handle(0.0, Input::Start);
        s.handle(0.5, Input::Pose(estimate(3.0, 1.075, 0.0, 0.5)));
        s.handle(
            1.0,
            Input::Heard {
                text: "take me to room 104".into(),
                confidence: 0.9,
            },
        );
        s.handle(
            1.1,
            Input::Heard {
                text: "yes".into(),
                confidence: 0.9,
            },
        );
        // Plan and instruction queued on a fresh pose; the output is busy (a long
        // answer plays) until the pose has gone stale.
        let out = s.handle(1.2, Input::Pose(estimate(3.0, 1.075, 0.0, 1.2)));
        assert!(
            out.iter().any(|o| matches!(o, Output::Routed(_))),
            "{out:?}"
        );
        let mut t = 1.2;
        let mut ignored = 0.0;
        while t < 2.5 {
            t += 0.01;
            for o in s.handle(t, Input::Tick { speaking: true }) {
                collect(o, t, &mut ignored, &mut said, &mut dropped);
            }
        }
        run_until(&mut s, 2.6, 8.0, None, &mut said, &mut dropped);
        assert!(
            !said
                .iter()
                .any(|(_, w)| w.starts_with("Go straight") || w.starts_with("Turn")),
            "movement said on a stale pose: {said:?}"
        );
        assert!(
            dropped.iter().any(|(w, _)| w.starts_with("Go straight")),
            "the instruction is reported dropped: {dropped:?}"
        );
    }

    #[test]
    fn a_device_fault_cuts_the_marker_search_it_explains() {
        let mut s = demo();
        let (mut said, mut dropped) = (Vec::new(), Vec::new());
        s.handle(0.0, Input::Start);
        s.handle(0.5, Input::Pose(estimate(3.0, 1.075, 0.0, 0.5)));
        for (t, text) in [(1.0, "take me to room 104"), (1.1, "yes")] {
            s.handle(
                t,
                Input::Heard {
                    text: text.into(),
                    confidence: 0.9,
                },
            );
        }
        // Guided on fresh poses, then the poses stop (the camera hangs): the pose goes
        // stale first, "Please stop, I am looking for a marker." starts; 20 ms later the
        // camera is declared stopped.
        run_until(
            &mut s,
            1.1,
            6.0,
            Some((3.0, 1.075, 0.0)),
            &mut said,
            &mut dropped,
        );
        let mut t = 6.0;
        let mut cut = Vec::new();
        let mut search_started = None;
        while t < 7.0 && search_started.is_none() {
            t += 0.01;
            for o in s.handle(t, Input::Tick { speaking: true }) {
                if let Output::Say(u) = &o
                    && u.text.starts_with("Please stop, I am looking")
                {
                    search_started = Some(t);
                }
            }
        }
        assert!(search_started.is_some(), "no marker search on a stale pose");
        let out = s.handle(
            t + 0.02,
            Input::Device {
                device: waymark_voice::prompt::Device::Camera,
                working: false,
            },
        );
        let mut faults = Vec::new();
        for o in &out {
            match o {
                Output::Cut { text, .. } => cut.push(text.clone()),
                Output::Say(u) => faults.push(u.text.clone()),
                _ => {}
            }
        }
        let out = s.handle(t + 0.03, Input::Tick { speaking: true });
        for o in &out {
            match o {
                Output::Cut { text, .. } => cut.push(text.clone()),
                Output::Say(u) => faults.push(u.text.clone()),
                _ => {}
            }
        }
        assert_eq!(
            faults,
            ["The camera has stopped. Please stand still."],
            "{out:?}"
        );
        assert!(
            cut.iter()
                .any(|c| c.starts_with("Please stop, I am looking")),
            "{cut:?}"
        );
    }
}
