//! The dialog: a pure state machine from events to actions.
//!
//! `(state, event) -> (state, actions)`, with no clocks, audio, devices or planner
//! inside. The app feeds [`Event`]s (recognised speech, poses, planner results, clock
//! ticks) into [`Dialog::handle`] and executes the [`Action`]s it returns: it phrases
//! and speaks [`Action::Say`], runs the planner for [`Action::Plan`] and feeds the
//! answer back as [`Event::Route`], and points the turret.
//!
//! **Safety.** Every prompt goes through one function, `Dialog::say`, and that function
//! refuses any movement prompt (turn, walk) unless the newest pose is fresh: not lost
//! and no older than [`DialogConfig::stale_after_s`] at the dialog's notion of now (the
//! latest [`Event::Tick`], or the hand-over time of the latest [`Event::Pose`]). A pose
//! stamped after the time it is handed over is never fresh and is ignored. Instead the
//! wearer hears
//! "Please stop, I am looking for a marker." once and the turret sweeps; when a fresh
//! pose returns, "Marker found." and the current instruction.

use nalgebra::Point2;
use serde::{Deserialize, Serialize};
use waymark_maps::destination::{Category, Destination};
use waymark_maps::guidance::{GuidanceConfig, Guide, Instruction};
use waymark_maps::pose::{Pose2, PoseEstimate, position};
use waymark_maps::route::{PlanError, Route};

use crate::intent::{self, Intent, Stakes};
use crate::matching::{MatchResult, Matcher};
use crate::phrasing::{Phraser, TurnWords, Units, Verbosity};
use crate::prompt::{
    BEAR_RAD, BEAR_SLIGHT_RAD, Device, Place, Prompt, Relative, Side, Target, VoiceChange,
};

/// A pose may be stamped this far after the dialog's now and still count (rounding of
/// the caller's clock arithmetic), seconds.
const FUTURE_TOLERANCE_S: f64 = 1e-6;

/// A route the planner found, and which of the requested goals it leads to.
#[derive(Clone, Debug, PartialEq)]
pub struct PlannedRoute {
    /// The destination the route ends at (one of the `goals` of [`Action::Plan`]: the
    /// nearest by walking distance).
    pub destination_id: String,
    /// The route, from the pose given in [`Action::Plan`].
    pub route: Route,
}

/// What the turret should do.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TurretRequest {
    /// Sweep to find any marker: the pose is lost or stale.
    Sweep,
    /// A marker is in view again: keep tracking it.
    Track {
        /// The cuboid the new pose was measured from, if known.
        marker_id: Option<u32>,
    },
}

/// Something that happened, fed to [`Dialog::handle`].
#[derive(Clone, Debug, PartialEq)]
pub enum Event {
    /// The app started: greet and ask where to go.
    Start,
    /// Speech was recognised.
    Heard {
        /// The transcript.
        text: String,
        /// Recogniser confidence in `[0, 1]`.
        confidence: f32,
    },
    /// A new pose estimate, handed over at `now_s` (seconds on the clock of
    /// [`Event::Tick`]): the dialog's now moves on to `now_s` first. A pose stamped after
    /// `now_s` is never fresh and is ignored.
    Pose {
        /// The estimate, stamped with the time it was measured.
        estimate: PoseEstimate,
        /// When it is handed over.
        now_s: f64,
    },
    /// The localizer lost every marker.
    PoseLost,
    /// A device of the rig stopped working (`working` false) or works again (true). A
    /// fault is said once; while any device is faulty no pose is guided on, so no
    /// movement prompt is said; when it works again guidance goes on from the next
    /// fresh pose, the conversation unchanged.
    Device {
        /// The device.
        device: Device,
        /// True when it works again.
        working: bool,
    },
    /// The planner's answer to [`Action::Plan`].
    Route(Result<PlannedRoute, PlanError>),
    /// The clock: now, in seconds on the same clock as pose stamps.
    Tick(f64),
}

/// Something the app must do.
#[derive(Clone, Debug, PartialEq)]
pub enum Action {
    /// Speak a prompt (phrase it with [`Dialog::phraser`]).
    Say(Prompt),
    /// Plan from `from` to the goal among `goals` (destination ids) that is nearest by
    /// walking distance; answer with [`Event::Route`] naming that goal.
    Plan {
        /// The wearer's pose.
        from: Pose2,
        /// Candidate destination ids.
        goals: Vec<String>,
    },
    /// Point the turret.
    PointTurret(TurretRequest),
    /// Guidance ended: arrived or cancelled.
    Finished,
}

/// What the dialog makes of one utterance ([`Dialog::interpret`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Interpretation {
    /// The intent of the words (a bare place name is a [`Intent::GoTo`]).
    pub intent: Intent,
    /// The destination a request names, when exactly one matches.
    pub destination: Option<String>,
    /// What the dialog does with it.
    pub decision: Decision,
}

/// Whether the dialog acts on an utterance.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Decision {
    /// Acted on.
    Act,
    /// A plausible request below the accept threshold: asked about ("Did you say …?").
    Ask,
    /// Not acted on.
    Reject(RejectReason),
}

/// Why an utterance is not acted on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RejectReason {
    /// The recogniser returned no words.
    NothingHeard,
    /// The words are no command the dialog knows.
    NotACommand,
    /// The recogniser was not sure enough.
    LowConfidence,
}

impl RejectReason {
    /// Plain words for `waymark listen`.
    pub fn words(self) -> &'static str {
        match self {
            RejectReason::NothingHeard => "nothing in the grammar was heard",
            RejectReason::NotACommand => "not a command",
            RejectReason::LowConfidence => "below the confidence threshold",
        }
    }
}

/// Settings of the dialog. Read from the app's TOML; every field has a default.
///
/// Some settings protect the wearer and are refused past what is safe
/// ([`DialogConfig::check_safety`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DialogConfig {
    /// Tolerances of guidance (heading bands, radii, off-route distance). Not read from
    /// a config file (it is in radians): the app's `[guidance]` section, in degrees,
    /// sets it, so a `guidance` key here is refused rather than silently overwritten.
    #[serde(skip)]
    pub guidance: GuidanceConfig,
    /// A pose older than this (seconds) is stale: no movement prompt is given from it.
    pub stale_after_s: f64,
    /// Farther than [`GuidanceConfig::off_route_m`] from the route for this long
    /// (seconds) triggers a re-plan. NavCog3 waits 10 s at 6 m; our pose is better.
    pub off_route_s: f64,
    /// The same prompt is not said again within this many seconds (unless asked to
    /// repeat, or it changes what the wearer must do).
    pub repeat_min_s: f64,
    /// During guidance, "Sorry, I didn't catch that." at most once per this many seconds.
    pub reask_min_s: f64,
    /// Speech below this recogniser confidence is not acted on.
    pub min_confidence: f32,
    /// A request to go somewhere heard with a confidence from this up to
    /// `min_confidence` is asked about ("Did you say room one oh three?") instead of
    /// refused. Only requests: they are confirmed anyway, so asking costs one question.
    pub ask_confidence: f32,
    /// Unit of spoken distances.
    pub units: Units,
    /// How much is said.
    pub verbosity: Verbosity,
    /// Novices hear "Keep going" after each this many metres of straight walking.
    pub reassure_every_m: f64,
    /// Novices hear landmarks (restrooms, fountains, exits, elevators, stairs, fire
    /// extinguishers; not rooms) they pass within this distance (metres).
    pub landmark_radius_m: f64,
    /// Arrival says no side when the place is nearer than this (metres).
    pub arrival_side_min_m: f64,
    /// "What is around me" names the places within this distance (metres).
    pub around_radius_m: f64,
    /// How a turn taken walking at a corner is said: `degrees` ("Turn left, about 90
    /// degrees.", to 15°) or `clock` ("Turn to your 9 o'clock.", to 30°).
    pub turns: TurnWords,
    /// A real turn of the route is announced ("In 3 metres, turn left.") once it is this
    /// near (metres); 0 announces none.
    pub turn_warning_m: f64,
    /// A wearer being guided whose camera has seen no marker for this long (seconds)
    /// while standing still is asked to turn slowly on the spot until one is found
    /// (facing a wall, the turret's sweep alone may never find one). Turning on the spot
    /// moves the wearer nowhere, so it is allowed without a pose; walking never is.
    pub search_turn_after_s: f64,
    /// Novices hear at most one landmark per this many seconds.
    pub landmark_min_interval_s: f64,
}

impl Default for DialogConfig {
    fn default() -> Self {
        Self {
            guidance: GuidanceConfig::default(),
            stale_after_s: 0.5,
            off_route_s: 3.0,
            repeat_min_s: 4.0,
            reask_min_s: 5.0,
            min_confidence: 0.5,
            ask_confidence: 0.25,
            units: Units::Metres,
            verbosity: Verbosity::Novice,
            reassure_every_m: 10.0,
            landmark_radius_m: 1.5,
            arrival_side_min_m: 0.3,
            around_radius_m: 5.0,
            turns: TurnWords::Degrees,
            turn_warning_m: 4.0,
            search_turn_after_s: 8.0,
            landmark_min_interval_s: 5.0,
        }
    }
}

/// A setting refused because it would endanger the wearer.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{key} = {value} is refused: {why} (allowed: {allowed})")]
pub struct UnsafeSetting {
    /// The setting, as the configuration file names it (`[dialog] stale_after_s`).
    pub key: &'static str,
    /// The value given, in the file's units.
    pub value: f64,
    /// The values allowed.
    pub allowed: &'static str,
    /// Why the limit exists.
    pub why: &'static str,
}

impl DialogConfig {
    /// Checks the settings that protect the wearer; each refusal says why. Every
    /// front-end runs this before guiding anyone.
    ///
    /// | setting | allowed | why |
    /// |---|---|---|
    /// | `[dialog] stale_after_s` | (0, 1] s | guidance on an older pose sends a walking person (1 m/s) on from where they were |
    /// | `[dialog] off_route_s` | [0, 10] s | longer, a person off the route walks on unwarned (NavCog3 waits at most 10 s) |
    /// | `[guidance] off_route_m` | (0, 3] m | farther off, a corridor's wall or a door is crossed before a re-plan |
    /// | `[guidance] heading_tolerance_deg` | (0, 45]° | a wider band lets a person walk diagonally into a wall |
    /// | `[guidance] arrival_radius_m` | (0, 2] m | "You have arrived" farther away leaves a blind person short of the door |
    pub fn check_safety(&self) -> Result<(), UnsafeSetting> {
        let g = &self.guidance;
        let checks = [
            (
                "[dialog] stale_after_s",
                self.stale_after_s,
                self.stale_after_s > 0.0 && self.stale_after_s <= 1.0,
                "above 0 and at most 1 s",
                "a pose older than 1 s is not where a walking person is (at 1 m/s they have moved a metre)",
            ),
            (
                "[dialog] off_route_s",
                self.off_route_s,
                (0.0..=10.0).contains(&self.off_route_s),
                "0 to 10 s",
                "a person off the route must be told within 10 s",
            ),
            (
                "[guidance] off_route_m",
                g.off_route_m,
                g.off_route_m > 0.0 && g.off_route_m <= 3.0,
                "above 0 and at most 3 m",
                "farther off the route a person meets walls and doors before being re-routed",
            ),
            (
                "[guidance] heading_tolerance_deg",
                g.heading_tolerance_rad.to_degrees(),
                g.heading_tolerance_rad > 0.0
                    && g.heading_tolerance_rad <= 45f64.to_radians() + 1e-12,
                "above 0 and at most 45°",
                "a wider heading band lets a person walk diagonally into a wall",
            ),
            (
                "[guidance] arrival_radius_m",
                g.arrival_radius_m,
                g.arrival_radius_m > 0.0 && g.arrival_radius_m <= 2.0,
                "above 0 and at most 2 m",
                "\"You have arrived\" farther away leaves a blind person short of the place",
            ),
        ];
        for (key, value, ok, allowed, why) in checks {
            // NaN fails every comparison, so it is refused too.
            if !ok {
                return Err(UnsafeSetting {
                    key,
                    // As written in the file (degrees come back from radians with
                    // rounding noise).
                    value: (value * 1e9).round() / 1e9,
                    allowed,
                    why,
                });
            }
        }
        Ok(())
    }
}

/// Where the conversation is. Public so tests and the console can show it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum State {
    /// Before [`Event::Start`].
    Idle,
    /// Waiting for a destination.
    Ready,
    /// Asked "Did you mean A or B?".
    Choosing {
        /// The offered destination ids, in the order offered.
        candidates: Vec<String>,
    },
    /// Asked "Room 104. Shall I take you there?".
    Confirming {
        /// The destination understood.
        destination_id: String,
    },
    /// Waiting for the planner to pick the nearest place of a category.
    FindingNearest {
        /// The category asked for.
        category: Category,
    },
    /// Asked "The nearest restroom is …. Shall I take you there?".
    ConfirmingNearest {
        /// The category asked for.
        category: Category,
        /// The nearest place of it.
        destination_id: String,
    },
    /// Confirmed; waiting for a fresh pose and then for the route.
    Planning {
        /// The destination.
        destination_id: String,
    },
    /// Guiding the wearer.
    Guiding {
        /// The destination.
        destination_id: String,
    },
}

/// What the wearer was last told to do.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Told {
    Turn(Side),
    Walk,
}

/// Guidance in progress.
#[derive(Clone, Debug)]
struct Guidance {
    destination_id: String,
    guide: Guide,
    told: Option<Told>,
    current: Option<Instruction>,
    leg_index: usize,
    walked_from: Option<Point2<f64>>,
    off_route_since_s: Option<f64>,
    replanning: bool,
    passed: Vec<String>,
    /// The waypoint of the last corner announced ahead.
    warned: Option<usize>,
    /// When the last landmark was told, seconds.
    last_landmark_s: Option<f64>,
    /// Where and when the walking wearer was last seen making progress.
    progress: Option<(Point2<f64>, f64)>,
    /// Where the wearer was last found standing although told to walk: stuck there a
    /// second time, something is in the way and the route is planned afresh.
    stuck_at: Option<Point2<f64>>,
}

impl Guidance {
    fn new(destination_id: String, route: Route, config: GuidanceConfig) -> Self {
        let guide = Guide::new(route, config);
        Self {
            destination_id,
            leg_index: guide.next_index(),
            guide,
            told: None,
            current: None,
            walked_from: None,
            off_route_since_s: None,
            replanning: false,
            passed: Vec::new(),
            warned: None,
            last_landmark_s: None,
            progress: None,
            stuck_at: None,
        }
    }
}

/// How a prompt is said.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Mode {
    /// Subject to the repeat rate limit.
    RateLimited,
    /// Said even if the same words were said moments ago: the wearer asked, or it
    /// changes what the wearer must do.
    Always,
}

/// The voice dialog. See the module docs.
#[derive(Clone, Debug)]
pub struct Dialog {
    destinations: Vec<Destination>,
    matcher: Matcher,
    config: DialogConfig,
    phraser: Phraser,
    state: State,
    now_s: f64,
    pose: Option<PoseEstimate>,
    pose_lost: bool,
    searching: bool,
    /// When the current search began, and whether the wearer was asked to turn to find
    /// a marker ([`DialogConfig::search_turn_after_s`]).
    search_since_s: f64,
    search_turn_asked: bool,
    /// The wearer was told that no marker can be found here ([`Prompt::StillLost`]).
    search_gave_up: bool,
    pending_plan: Option<Vec<String>>,
    guidance: Option<Guidance>,
    spoken_at: Vec<(String, f64)>,
    last_prompt: Option<Prompt>,
    last_reask_s: Option<f64>,
    /// Utterances in a row not understood (outside guidance), for the way out.
    misses: u32,
    /// Guidance is paused ("pause guidance"): no movement prompts until "resume".
    paused: bool,
    /// The devices that have failed and not come back: no pose is fresh meanwhile.
    device_faults: Vec<Device>,
    /// Routes planned afresh because something was in the way, since the route was
    /// asked for or guidance resumed (see [`MAX_BLOCKED_RETRIES`]).
    blocked_retries: u32,
    /// Speaking rate and volume steps asked for by voice (0 is the configured voice).
    rate_step: i32,
    volume_step: i32,
}

/// Steps of "speak faster"/"slower" and "louder"/"quieter" each way.
const RATE_STEPS: i32 = 3;
const VOLUME_STEPS_DOWN: i32 = 3;
const VOLUME_STEPS_UP: i32 = 2;

fn side_of(angle_rad: f64) -> Side {
    if angle_rad >= 0.0 {
        Side::Left
    } else {
        Side::Right
    }
}

/// A turn of the route is announced ahead only from this far (metres); a nearer one is
/// told at the corner.
const MIN_TURN_WARNING_M: f64 = 1.5;

/// A search that lasted this many times [`DialogConfig::search_turn_after_s`] (the
/// wearer turned on the spot and still no marker) ends in a way out
/// ([`Prompt::StillLost`]).
const SEARCH_WAY_OUT_FACTOR: f64 = 3.0;

/// Routes planned afresh around something in the way before guidance stops and says
/// so ([`Prompt::StillBlocked`]): a new way that leads into it again will not help.
const MAX_BLOCKED_RETRIES: u32 = 2;

/// A wearer told to walk who moved less than this (metres) in [`STUCK_S`] is standing.
const STUCK_M: f64 = 0.3;
/// See [`STUCK_M`], seconds.
const STUCK_S: f64 = 5.0;

/// "Bear left." for a correction near [`BEAR_RAD`], "a little" near [`BEAR_SLIGHT_RAD`].
fn bear_prompt(angle_rad: f64) -> Prompt {
    Prompt::Bear {
        side: side_of(angle_rad),
        slight: angle_rad.abs() < 0.5 * (BEAR_RAD + BEAR_SLIGHT_RAD),
    }
}

/// The change to the voice a voice-setting intent asks for.
fn voice_change(intent: &Intent) -> Option<VoiceChange> {
    Some(match intent {
        Intent::SpeechRate { faster: true } => VoiceChange::Faster,
        Intent::SpeechRate { faster: false } => VoiceChange::Slower,
        Intent::Volume { louder: true } => VoiceChange::Louder,
        Intent::Volume { louder: false } => VoiceChange::Quieter,
        Intent::Detail { more: true } => VoiceChange::MoreDetail,
        Intent::Detail { more: false } => VoiceChange::LessDetail,
        _ => return None,
    })
}

fn turn_prompt(angle_rad: f64) -> Prompt {
    Prompt::Turn {
        side: side_of(angle_rad),
        around: angle_rad.abs() > 135f64.to_radians(),
    }
}

impl Dialog {
    /// A dialog over the destinations of a map.
    pub fn new(destinations: Vec<Destination>, config: DialogConfig) -> Self {
        let matcher = Matcher::new(&destinations);
        let phraser = Phraser::new(config.units, config.verbosity).with_turns(config.turns);
        Self {
            destinations,
            matcher,
            config,
            phraser,
            state: State::Idle,
            now_s: 0.0,
            pose: None,
            pose_lost: false,
            searching: false,
            search_since_s: 0.0,
            search_turn_asked: false,
            search_gave_up: false,
            pending_plan: None,
            guidance: None,
            spoken_at: Vec::new(),
            last_prompt: None,
            last_reask_s: None,
            misses: 0,
            paused: false,
            device_faults: Vec::new(),
            blocked_retries: 0,
            rate_step: 0,
            volume_step: 0,
        }
    }

    /// How the wearer has asked waymark to speak: the rate 1.15× per step of "speak
    /// faster" (0.66–1.52), the volume 1.25× per step of "louder" (0.51–1.56).
    pub fn voice(&self) -> crate::speech::VoiceAdjust {
        crate::speech::VoiceAdjust {
            rate: 1.15f32.powi(self.rate_step),
            volume: 1.25f32.powi(self.volume_step),
        }
    }

    /// True while guidance is paused by the wearer.
    pub fn paused(&self) -> bool {
        self.paused
    }

    /// Where the conversation is.
    pub fn state(&self) -> &State {
        &self.state
    }

    /// The phraser for this dialog's units and verbosity: words [`Action::Say`].
    pub fn phraser(&self) -> &Phraser {
        &self.phraser
    }

    /// The configuration.
    pub fn config(&self) -> &DialogConfig {
        &self.config
    }

    /// The destinations the dialog knows.
    pub fn destinations(&self) -> &[Destination] {
        &self.destinations
    }

    /// The guide in use while guiding (for displays and the simulator).
    pub fn guide(&self) -> Option<&Guide> {
        self.guidance.as_ref().map(|g| &g.guide)
    }

    /// The dialog's notion of now: the latest tick or pose hand-over time, seconds.
    pub fn now_s(&self) -> f64 {
        self.now_s
    }

    /// The last prompt said, if any.
    pub fn last_prompt(&self) -> Option<&Prompt> {
        self.last_prompt.as_ref()
    }

    /// True when speech heard with this recogniser confidence is acted on (at or above
    /// [`DialogConfig::min_confidence`]). The one threshold: whatever else reacts to the
    /// wearer's speech (barge-in cutting a prompt) asks this too.
    pub fn acts_on(&self, confidence: f32) -> bool {
        !confidence.is_nan() && confidence >= self.config.min_confidence
    }

    /// What the dialog makes of an utterance heard with this confidence, before acting
    /// on it: the intent, the destination it names (when one is clear), and whether it
    /// would act, ask about it, or refuse it and why. [`Dialog::handle`] decides with
    /// this; `waymark listen` prints it.
    pub fn interpret(&self, text: &str, confidence: f32) -> Interpretation {
        let intent = intent::parse(text);
        let (intent, destination) = match intent {
            Intent::GoTo { target } => {
                let id = match self.matcher.match_target(&target) {
                    MatchResult::One(id) => Some(id),
                    _ => None,
                };
                (Intent::GoTo { target }, id)
            }
            Intent::Unknown => {
                // A bare place name ("room one oh four") is a request.
                let heard = intent::normalize(text);
                match self.matcher.match_target(&heard) {
                    MatchResult::One(id) if !heard.is_empty() => {
                        (Intent::GoTo { target: heard }, Some(id))
                    }
                    _ => (Intent::Unknown, None),
                }
            }
            other => (other, None),
        };
        let decision = if text.split_whitespace().next().is_none() {
            Decision::Reject(RejectReason::NothingHeard)
        } else if intent == Intent::Unknown {
            Decision::Reject(RejectReason::NotACommand)
        } else if self.acts_on(confidence) {
            Decision::Act
        } else if intent.stakes() == Stakes::Request
            && confidence >= self.config.ask_confidence
            && destination.is_some()
        {
            Decision::Ask
        } else {
            Decision::Reject(RejectReason::LowConfidence)
        };
        Interpretation {
            intent,
            destination,
            decision,
        }
    }

    /// True while the newest pose may be guided on.
    pub fn pose_is_fresh(&self) -> bool {
        self.fresh_pose().is_some()
    }

    /// Handles one event and returns what to do, in order.
    pub fn handle(&mut self, event: Event) -> Vec<Action> {
        let mut out = Vec::new();
        match event {
            Event::Start => {
                self.reset_activity();
                self.state = State::Ready;
                self.say(Prompt::WhereTo, Mode::Always, &mut out);
            }
            Event::Heard { text, confidence } => self.on_heard(&text, confidence, &mut out),
            Event::Pose { estimate, now_s } => {
                if now_s.is_finite() {
                    self.now_s = self.now_s.max(now_s);
                }
                self.on_pose(estimate, &mut out);
            }
            Event::PoseLost => {
                self.pose_lost = true;
                if let Some(g) = &mut self.guidance {
                    g.off_route_since_s = None;
                }
                if self.needs_pose() {
                    self.start_search(&mut out);
                }
            }
            Event::Device { device, working } => self.on_device(device, working, &mut out),
            Event::Route(result) => self.on_route(result, &mut out),
            Event::Tick(now_s) => {
                self.now_s = self.now_s.max(now_s);
                if self.needs_pose() && self.fresh_pose().is_none() {
                    self.start_search(&mut out);
                    self.search_longer(&mut out);
                }
            }
        }
        out
    }

    // ----- pose and safety -----

    fn fresh_pose(&self) -> Option<&PoseEstimate> {
        if self.pose_lost || !self.device_faults.is_empty() {
            return None;
        }
        self.pose
            .as_ref()
            .filter(|p| p.age_s(self.now_s) <= self.config.stale_after_s)
    }

    /// True while the dialog depends on a live pose: guiding, or waiting to plan.
    fn needs_pose(&self) -> bool {
        self.guidance.is_some() || self.pending_plan.is_some()
    }

    /// A device failed or is back (see [`Event::Device`]).
    fn on_device(&mut self, device: Device, working: bool, out: &mut Vec<Action>) {
        let known = self.device_faults.contains(&device);
        if !working && !known {
            self.device_faults.push(device);
            if let Some(g) = &mut self.guidance {
                // Whatever the wearer was doing, they are now standing still.
                g.told = None;
            }
            // The fault's own words replace the marker search's: the wearer hears what
            // happened once, and nothing about turning to find a marker meanwhile.
            self.searching = true;
            self.search_since_s = self.now_s;
            self.search_turn_asked = true;
            self.search_gave_up = true;
            self.emit(Prompt::DeviceStopped { device }, out);
        } else if working && known {
            self.device_faults.retain(|d| *d != device);
            self.emit(Prompt::DeviceWorking { device }, out);
            if self.device_faults.is_empty() {
                self.search_turn_asked = false;
                self.search_gave_up = false;
                self.search_since_s = self.now_s;
                // Guiding: the wearer already stands still, so a quiet search, whose
                // later prompts start again from the beginning; the next fresh pose says
                // "Marker found." and the current instruction. Not guiding: nothing to
                // find.
                self.searching = self.needs_pose();
                if self.searching {
                    out.push(Action::PointTurret(TurretRequest::Sweep));
                }
            }
        }
    }

    /// The devices that have failed and are not back, in the order they failed.
    pub fn device_faults(&self) -> &[Device] {
        &self.device_faults
    }

    /// "Please stop, I am looking for a marker." once per loss, and sweep.
    fn start_search(&mut self, out: &mut Vec<Action>) {
        if self.searching {
            return;
        }
        self.searching = true;
        self.search_since_s = self.now_s;
        self.search_turn_asked = false;
        self.search_gave_up = false;
        if let Some(g) = &mut self.guidance {
            // Whatever the wearer was doing, they are now standing still.
            g.told = None;
        }
        self.emit(Prompt::LookingForMarker, out);
        out.push(Action::PointTurret(TurretRequest::Sweep));
    }

    /// A search that goes on while guiding: after `search_turn_after_s` the wearer is
    /// asked to turn on the spot, after [`SEARCH_WAY_OUT_FACTOR`] times as long they are
    /// told what they can do (each once per search).
    fn search_longer(&mut self, out: &mut Vec<Action>) {
        let after_s = self.config.search_turn_after_s;
        if self.guidance.is_none() || after_s <= 0.0 {
            return;
        }
        let searched_s = self.now_s - self.search_since_s;
        if !self.search_turn_asked && !self.paused && searched_s >= after_s {
            self.search_turn_asked = true;
            self.emit(Prompt::TurnToFindMarker, out);
        } else if self.search_turn_asked
            && !self.search_gave_up
            && searched_s >= SEARCH_WAY_OUT_FACTOR * after_s
        {
            // Turning found nothing: the place has no marker in reach, and without a
            // pose the wearer may not be told to move.
            self.search_gave_up = true;
            self.emit(Prompt::StillLost, out);
        }
    }

    /// The single place where prompts are produced. Movement prompts are refused
    /// unless the pose is fresh; then the wearer is asked to stop instead.
    fn say(&mut self, prompt: Prompt, how: Mode, out: &mut Vec<Action>) {
        if prompt.is_movement() && self.fresh_pose().is_none() {
            if self.searching {
                if how == Mode::Always {
                    self.emit(Prompt::LookingForMarker, out);
                }
            } else {
                self.start_search(out);
            }
            return;
        }
        if how == Mode::RateLimited {
            let text = self.phraser.say(&prompt);
            let recent = self
                .spoken_at
                .iter()
                .any(|(t, at)| *t == text && self.now_s - at < self.config.repeat_min_s);
            if recent {
                return;
            }
        }
        self.emit(prompt, out);
    }

    /// Records and pushes a prompt. Only [`Self::say`] and [`Self::start_search`]
    /// (which only says "stop") call this.
    fn emit(&mut self, prompt: Prompt, out: &mut Vec<Action>) {
        let text = self.phraser.say(&prompt);
        let now = self.now_s;
        let window = self.config.repeat_min_s;
        self.spoken_at
            .retain(|(t, at)| *t != text && now - at < window);
        self.spoken_at.push((text, now));
        self.last_prompt = Some(prompt.clone());
        out.push(Action::Say(prompt));
    }

    fn on_pose(&mut self, p: PoseEstimate, out: &mut Vec<Action>) {
        if self.pose.is_some_and(|old| p.stamp_s < old.stamp_s) {
            return; // out of order
        }
        if p.stamp_s.is_nan() || p.stamp_s > self.now_s + FUTURE_TOLERANCE_S {
            // Measured after now (a clock that jumped, a broken stamp) or not a number:
            // never fresh, and not kept either, lest it turn "fresh" once the clock
            // catches up with it.
            tracing::warn!(
                stamp_s = p.stamp_s,
                now_s = self.now_s,
                "pose stamped in the future ignored"
            );
            return;
        }
        self.pose = Some(p);
        self.pose_lost = false;
        if self.fresh_pose().is_none() {
            return; // already stale when it arrived
        }
        if self.searching {
            self.searching = false;
            if std::mem::take(&mut self.search_turn_asked) {
                // They are turning on the spot: stop them first.
                self.say(Prompt::Stop, Mode::Always, out);
            }
            self.say(Prompt::MarkerFound, Mode::Always, out);
            out.push(Action::PointTurret(TurretRequest::Track {
                marker_id: p.marker_id,
            }));
            if let Some(g) = &mut self.guidance {
                g.told = None; // announce the current instruction afresh
            }
        }
        if let Some(goals) = self.pending_plan.take() {
            out.push(Action::Plan {
                from: p.world_from_base,
                goals,
            });
        }
        self.guide_step(out);
    }

    // ----- guidance -----

    fn destination(&self, id: &str) -> Option<&Destination> {
        self.destinations.iter().find(|d| d.id == id)
    }

    fn place(&self, id: &str) -> Place {
        match self.destination(id) {
            Some(d) => Place::from(d),
            None => Place {
                id: id.to_string(),
                name: id.to_string(),
                pronunciation: None,
            },
        }
    }

    /// Turns the instruction for the newest fresh pose into prompts, when it changes.
    fn guide_step(&mut self, out: &mut Vec<Action>) {
        let Some(pose) = self.fresh_pose().copied() else {
            return;
        };
        let novice = self.config.verbosity == Verbosity::Novice;
        let p = position(&pose.world_from_base);
        let mut says: Vec<(Prompt, Mode)> = Vec::new();
        let mut plan: Option<Vec<String>> = None;
        let mut arrived: Option<String> = None;
        let mut give_up = false;
        {
            let Some(g) = self.guidance.as_mut() else {
                return;
            };
            if g.replanning || self.paused {
                return; // the wearer was told to stop; wait for the new route or resume
            }
            if g.guide.distance_to_route(p) > self.config.guidance.off_route_m {
                let since = *g.off_route_since_s.get_or_insert(pose.stamp_s);
                if pose.stamp_s - since >= self.config.off_route_s {
                    g.replanning = true;
                    g.told = None;
                    g.current = None;
                    g.off_route_since_s = None;
                    says.push((Prompt::OffRoute, Mode::Always));
                    plan = Some(vec![g.destination_id.clone()]);
                }
            } else {
                g.off_route_since_s = None;
            }
            if plan.is_none() {
                // A wearer told to walk who has not moved for a while is standing (a
                // prompt that never played, a wall): tell them afresh.
                if self.config.guidance.calm
                    && g.told == Some(Told::Walk)
                    && !g.guide.turning_walking()
                {
                    match g.progress {
                        Some((at, t)) if (p - at).norm() < STUCK_M => {
                            if pose.stamp_s - t >= STUCK_S {
                                g.told = None;
                                g.progress = None;
                                if g.stuck_at.is_some_and(|s| (p - s).norm() < STUCK_M) {
                                    g.stuck_at = None;
                                    g.current = None;
                                    if self.blocked_retries < MAX_BLOCKED_RETRIES {
                                        // Told afresh and still here: a way around it.
                                        self.blocked_retries += 1;
                                        g.replanning = true;
                                        says.push((Prompt::Blocked, Mode::Always));
                                        plan = Some(vec![g.destination_id.clone()]);
                                    } else {
                                        // The new ways lead into it too: stop, and say
                                        // what the wearer can do.
                                        give_up = true;
                                    }
                                } else {
                                    g.stuck_at = Some(p);
                                }
                            }
                        }
                        _ => g.progress = Some((p, pose.stamp_s)),
                    }
                } else {
                    g.progress = None;
                }
            }
            if give_up {
                g.told = None;
            } else if plan.is_none() {
                // The guide corrects a walking wearer walking (bears, corner turns) and
                // turns a standing one in place.
                let calm = self.config.guidance.calm;
                g.guide.set_walking(calm && g.told == Some(Told::Walk));
                let instruction = g.guide.update_at(&pose.world_from_base, pose.stamp_s);
                tracing::trace!(
                    t_s = pose.stamp_s,
                    ?instruction,
                    told = ?g.told,
                    next = g.guide.next_index(),
                    "guide"
                );
                let new_leg = g.guide.next_index() != g.leg_index;
                g.leg_index = g.guide.next_index();
                // Calm: how far straight on (to the next real turn); else to the next
                // waypoint.
                let straight_on_m = match instruction {
                    Instruction::Straight { distance_m } if !calm => distance_m,
                    _ => g.guide.straight_on_m(p),
                };
                // What "repeat" says: after a bear or a corner turn, walking on.
                g.current = Some(match instruction {
                    Instruction::Bear { .. } | Instruction::Turn { .. } => Instruction::Straight {
                        distance_m: straight_on_m,
                    },
                    other => other,
                });
                match instruction {
                    Instruction::Arrive => arrived = Some(g.destination_id.clone()),
                    Instruction::Rotate { angle_rad } => {
                        let side = side_of(angle_rad);
                        if g.told != Some(Told::Turn(side)) {
                            g.told = Some(Told::Turn(side));
                            says.push((turn_prompt(angle_rad), Mode::Always));
                        }
                    }
                    Instruction::Bear { angle_rad } => {
                        says.push((bear_prompt(angle_rad), Mode::Always));
                    }
                    Instruction::Turn { angle_rad } => {
                        // Taken walking: the wearer turns and walks on, no "Stop.".
                        g.told = Some(Told::Walk);
                        g.walked_from = Some(p);
                        let angle_rad = self.config.turns.said_rad(angle_rad);
                        says.push((Prompt::TurnBy { angle_rad }, Mode::Always));
                    }
                    Instruction::Straight { .. } => match g.told {
                        Some(Told::Walk) => {
                            let ahead = g
                                .guide
                                .upcoming_turn(p)
                                .filter(|_| calm && !g.guide.turning_walking());
                            let warn_m = self.config.turn_warning_m;
                            let walked = g.walked_from.map_or(0.0, |from| (p - from).norm());
                            match ahead {
                                Some(turn)
                                    if turn.distance_m <= warn_m
                                        && g.warned != Some(turn.waypoint) =>
                                {
                                    // Once per corner; one that is already close is
                                    // told at the corner only.
                                    g.warned = Some(turn.waypoint);
                                    tracing::debug!(
                                        waypoint = turn.waypoint,
                                        next = g.guide.next_index(),
                                        distance_m = turn.distance_m,
                                        angle_deg = turn.angle_rad.to_degrees(),
                                        x = p.x,
                                        y = p.y,
                                        "turn ahead"
                                    );
                                    if turn.distance_m >= MIN_TURN_WARNING_M {
                                        says.push((
                                            Prompt::TurnAhead {
                                                distance_m: turn.distance_m,
                                                angle_rad: turn.angle_rad,
                                            },
                                            Mode::Always,
                                        ));
                                    }
                                }
                                // Distance updates at a minimum spacing, not near a
                                // corner (the warning says it).
                                _ if calm
                                    && novice
                                    && walked >= self.config.reassure_every_m
                                    && straight_on_m >= warn_m.max(1.5) + 2.0 =>
                                {
                                    g.walked_from = Some(p);
                                    says.push((
                                        Prompt::KeepGoing {
                                            distance_m: straight_on_m,
                                        },
                                        Mode::RateLimited,
                                    ));
                                }
                                // Before calm guidance: on every new leg too.
                                _ if !calm
                                    && novice
                                    && straight_on_m >= 1.5
                                    && (new_leg || walked >= self.config.reassure_every_m) =>
                                {
                                    g.walked_from = Some(p);
                                    says.push((
                                        Prompt::KeepGoing {
                                            distance_m: straight_on_m,
                                        },
                                        Mode::RateLimited,
                                    ));
                                }
                                _ => {}
                            }
                        }
                        told => {
                            if matches!(told, Some(Told::Turn(_))) {
                                says.push((Prompt::Stop, Mode::Always));
                            }
                            g.told = Some(Told::Walk);
                            g.walked_from = Some(p);
                            says.push((
                                Prompt::GoStraight {
                                    distance_m: straight_on_m,
                                },
                                Mode::Always,
                            ));
                        }
                    },
                }
            }
        }
        if give_up {
            return self.halt(Prompt::StillBlocked, out);
        }
        if novice && arrived.is_none() && plan.is_none() {
            says.extend(self.landmarks(&pose.world_from_base));
        }
        for (prompt, how) in says {
            self.say(prompt, how, out);
        }
        if let Some(goals) = plan {
            out.push(Action::Plan {
                from: pose.world_from_base,
                goals,
            });
        }
        if let Some(id) = arrived {
            let (side, description) = match self.destination(&id) {
                Some(d) => {
                    let (a, dist) = Relative::bearing(&pose.world_from_base, d.position);
                    let side =
                        (dist >= self.config.arrival_side_min_m).then(|| Relative::quadrant(a));
                    (side, d.description.clone())
                }
                None => (None, None),
            };
            let place = self.place(&id);
            self.say(
                Prompt::Arrived {
                    place,
                    side,
                    description,
                },
                Mode::Always,
                out,
            );
            self.reset_activity();
            self.state = State::Ready;
            out.push(Action::Finished);
        }
    }

    /// Places the walking novice is passing now, each announced once.
    fn landmarks(&mut self, pose: &Pose2) -> Vec<(Prompt, Mode)> {
        let Some(g) = self.guidance.as_ref() else {
            return Vec::new();
        };
        if g.told != Some(Told::Walk)
            || (self.config.guidance.calm
                && g.last_landmark_s
                    .is_some_and(|t| self.now_s - t < self.config.landmark_min_interval_s))
        {
            return Vec::new();
        }
        let goal = g.destination_id.clone();
        let mut found = Vec::new();
        for d in &self.destinations {
            // Rooms and offices line every corridor; only real landmarks are told.
            let landmark = !matches!(
                d.category,
                Category::Room | Category::Office | Category::Other
            );
            if !landmark || d.id == goal || g.passed.contains(&d.id) {
                continue;
            }
            let (a, dist) = Relative::bearing(pose, d.position);
            if dist > self.config.landmark_radius_m {
                continue;
            }
            if let Some(side) = Relative::quadrant(a).side() {
                found.push((d.id.clone(), Place::from(d), side));
            }
        }
        found.sort_by(|a, b| a.0.cmp(&b.0));
        let mut says = Vec::new();
        if let Some(g) = self.guidance.as_mut() {
            // Calm: one at a time (the first by id); the others when their turn comes,
            // if still near.
            let take = if self.config.guidance.calm {
                1
            } else {
                found.len()
            };
            for (id, place, side) in found.into_iter().take(take) {
                g.passed.push(id);
                g.last_landmark_s = Some(self.now_s);
                says.push((Prompt::Passing { place, side }, Mode::RateLimited));
            }
        }
        says
    }

    fn on_route(&mut self, result: Result<PlannedRoute, PlanError>, out: &mut Vec<Action>) {
        match self.state.clone() {
            State::FindingNearest { category } => match result {
                Ok(planned)
                    if self
                        .destination(&planned.destination_id)
                        .is_some_and(|d| d.category == category) =>
                {
                    let place = self.place(&planned.destination_id);
                    self.state = State::ConfirmingNearest {
                        category,
                        destination_id: planned.destination_id,
                    };
                    self.say(
                        Prompt::ConfirmNearest {
                            category,
                            place,
                            distance_m: planned.route.length_m,
                        },
                        Mode::Always,
                        out,
                    );
                }
                Ok(_) => {}
                Err(_) => {
                    self.say(
                        Prompt::NoRoute {
                            target: Target::Nearest(category),
                        },
                        Mode::Always,
                        out,
                    );
                    self.state = State::Ready;
                    self.say(Prompt::WhereTo, Mode::Always, out);
                }
            },
            State::Planning { destination_id } => match result {
                Ok(planned) if planned.destination_id == destination_id => {
                    let place = self.place(&destination_id);
                    let distance_m = planned.route.length_m;
                    self.guidance = Some(Guidance::new(
                        destination_id.clone(),
                        planned.route,
                        self.config.guidance,
                    ));
                    self.state = State::Guiding { destination_id };
                    self.say(
                        Prompt::RouteSummary { place, distance_m },
                        Mode::Always,
                        out,
                    );
                    self.start_or_search(out);
                }
                Ok(_) => {}
                Err(_) => {
                    self.route_failed(&destination_id, out);
                    self.say(Prompt::WhereTo, Mode::Always, out);
                }
            },
            State::Guiding { destination_id }
                if self.guidance.as_ref().is_some_and(|g| g.replanning) =>
            {
                match result {
                    Ok(planned) if planned.destination_id == destination_id => {
                        if let Some(g) = &mut self.guidance {
                            let passed = std::mem::take(&mut g.passed);
                            *g = Guidance::new(
                                destination_id.clone(),
                                planned.route,
                                self.config.guidance,
                            );
                            g.passed = passed;
                        }
                        self.start_or_search(out);
                    }
                    Ok(_) => {}
                    Err(_) => {
                        self.route_failed(&destination_id, out);
                        out.push(Action::Finished);
                    }
                }
            }
            _ => {} // an answer nobody waits for any more
        }
    }

    /// The first instruction of a new route, or the request to stop if the pose is stale.
    fn start_or_search(&mut self, out: &mut Vec<Action>) {
        if self.fresh_pose().is_some() {
            self.guide_step(out);
        } else {
            self.start_search(out);
        }
    }

    /// Drops guidance, pending plans and the marker search.
    fn reset_activity(&mut self) {
        self.paused = false;
        self.blocked_retries = 0;
        self.guidance = None;
        self.pending_plan = None;
        self.searching = false;
    }

    // ----- speech -----

    fn guiding(&self) -> bool {
        matches!(self.state, State::Guiding { .. } | State::Planning { .. })
    }

    fn not_understood(&mut self, out: &mut Vec<Action>) {
        if self.guiding() {
            let now = self.now_s;
            if self
                .last_reask_s
                .is_some_and(|t| now - t < self.config.reask_min_s)
            {
                return;
            }
            self.last_reask_s = Some(now);
            self.say(Prompt::NotUnderstood, Mode::RateLimited, out);
        } else {
            // Never a loop of the same refusal: the second miss in a row offers what can
            // be said here, the third and later point to help.
            self.misses += 1;
            let prompt = match self.misses {
                1 => Prompt::NotUnderstood,
                2 => self.offer(),
                _ => Prompt::SayHelp,
            };
            self.say(prompt, Mode::Always, out);
        }
    }

    /// The places one can ask for in this building: a room as an example, and the
    /// kinds of place it has.
    fn offer(&self) -> Prompt {
        let example = self
            .destinations
            .iter()
            .find(|d| d.category == Category::Room)
            .map(Place::from);
        let mut categories: Vec<Category> = Vec::new();
        for d in &self.destinations {
            let askable = !matches!(
                d.category,
                Category::Room | Category::Office | Category::Other | Category::FireExtinguisher
            );
            if askable && !categories.contains(&d.category) {
                categories.push(d.category);
            }
        }
        categories.truncate(3);
        Prompt::Offer {
            example,
            categories,
        }
    }

    fn on_heard(&mut self, text: &str, confidence: f32, out: &mut Vec<Action>) {
        let reading = self.interpret(text, confidence);
        match reading.decision {
            Decision::Reject(RejectReason::LowConfidence | RejectReason::NothingHeard) => {
                return self.not_understood(out);
            }
            Decision::Ask => match (&reading.destination, self.guiding()) {
                (Some(id), false) => {
                    // Not sure enough to act, sure enough to ask: one question instead of
                    // a refusal. "Yes" plans the route, as after "Shall I take you there?".
                    let id = id.clone();
                    let place = self.place(&id);
                    self.state = State::Confirming { destination_id: id };
                    return self.say(Prompt::DidYouSay { place }, Mode::Always, out);
                }
                _ => return self.not_understood(out),
            },
            Decision::Act => self.misses = 0,
            Decision::Reject(RejectReason::NotACommand) => {}
        }
        let intent = intent::parse(text);
        match intent {
            Intent::AroundMe => return self.around_me(out),
            Intent::SpeechRate { .. } | Intent::Volume { .. } | Intent::Detail { .. } => {
                if let Some(change) = voice_change(&intent) {
                    return self.change_voice(change, out);
                }
            }
            Intent::Pause => return self.pause(out),
            Intent::Stop if self.guidance.is_some() => return self.halt(Prompt::Stopped, out),
            Intent::Stop => return self.cancel(out),
            Intent::Resume => return self.resume(out),
            Intent::Cancel => return self.cancel(out),
            Intent::Repeat => return self.repeat(out),
            Intent::WhatNext => {
                if self.guiding() {
                    return self.repeat(out);
                }
                return self.say(Prompt::WhereTo, Mode::Always, out);
            }
            Intent::WhereAmI => return self.where_am_i(out),
            Intent::Help => {
                let guiding = self.guiding();
                return self.say(Prompt::Help { guiding }, Mode::Always, out);
            }
            Intent::HowFar => return self.how_far(out),
            _ => {}
        }
        match self.state.clone() {
            State::Guiding { destination_id } | State::Planning { destination_id } => {
                match intent {
                    Intent::GoTo { .. } | Intent::Nearest { .. } => {
                        let place = self.place(&destination_id);
                        self.say(Prompt::Busy { place }, Mode::Always, out);
                    }
                    Intent::Unknown => self.not_understood(out),
                    _ => {} // a stray "yes" or "no" during guidance says nothing
                }
            }
            State::Choosing { candidates } => match intent {
                Intent::Choose { index } => {
                    let i = if index == usize::MAX {
                        candidates.len().saturating_sub(1)
                    } else {
                        index
                    };
                    match candidates.get(i) {
                        Some(id) => self.confirm(id.clone(), out),
                        None => self.ask_choice(candidates, out),
                    }
                }
                Intent::GoTo { target } => match self.matcher.match_among(&target, &candidates) {
                    MatchResult::One(id) => self.confirm(id, out),
                    _ => self.resolve(&target, out),
                },
                Intent::Unknown => {
                    let heard = intent::normalize(text);
                    match self.matcher.match_among(&heard, &candidates) {
                        MatchResult::One(id) => self.confirm(id, out),
                        _ => match self.matcher.match_target(&heard) {
                            MatchResult::One(id) => self.confirm(id, out),
                            _ => {
                                self.say(Prompt::NotUnderstood, Mode::Always, out);
                                self.ask_choice(candidates, out);
                            }
                        },
                    }
                }
                Intent::No => self.ask_where_to(out),
                Intent::Nearest { category } => self.find_nearest(category, out),
                _ => self.ask_choice(candidates, out),
            },
            State::Confirming { destination_id }
            | State::ConfirmingNearest { destination_id, .. } => match intent {
                Intent::Yes => {
                    self.state = State::Planning {
                        destination_id: destination_id.clone(),
                    };
                    self.request_plan(vec![destination_id], out);
                }
                Intent::No => self.ask_where_to(out),
                Intent::GoTo { target } => self.resolve(&target, out),
                Intent::Nearest { category } => self.find_nearest(category, out),
                _ => {
                    let heard = intent::normalize(text);
                    if self.bare_name(&heard, out) {
                        return;
                    }
                    self.say(Prompt::NotUnderstood, Mode::Always, out);
                    let again = self.last_question();
                    if let Some(q) = again {
                        self.say(q, Mode::Always, out);
                    }
                }
            },
            State::Idle | State::Ready | State::FindingNearest { .. } => match intent {
                Intent::GoTo { target } => self.resolve(&target, out),
                Intent::Nearest { category } => self.find_nearest(category, out),
                Intent::Unknown => {
                    let heard = intent::normalize(text);
                    if !self.bare_name(&heard, out) {
                        self.not_understood(out);
                    }
                }
                _ => self.ask_where_to(out),
            },
        }
    }

    /// The confirmation question of the current state, to ask again.
    fn last_question(&self) -> Option<Prompt> {
        match &self.state {
            State::Confirming { destination_id } => Some(Prompt::Confirm {
                place: self.place(destination_id),
            }),
            State::ConfirmingNearest { .. } => self
                .last_prompt
                .clone()
                .filter(|p| matches!(p, Prompt::ConfirmNearest { .. })),
            _ => None,
        }
    }

    /// Treats text outside the grammar as a place name when it clearly is one.
    fn bare_name(&mut self, heard: &str, out: &mut Vec<Action>) -> bool {
        match self.matcher.match_target(heard) {
            MatchResult::One(_) | MatchResult::Ambiguous(_) => {
                self.resolve(heard, out);
                true
            }
            MatchResult::None { .. } => false,
        }
    }

    fn ask_where_to(&mut self, out: &mut Vec<Action>) {
        self.state = State::Ready;
        self.pending_plan = None;
        self.say(Prompt::WhereTo, Mode::Always, out);
    }

    fn ask_choice(&mut self, candidates: Vec<String>, out: &mut Vec<Action>) {
        let places = candidates.iter().map(|id| self.place(id)).collect();
        self.state = State::Choosing { candidates };
        self.say(Prompt::Choose { places }, Mode::Always, out);
    }

    fn confirm(&mut self, id: String, out: &mut Vec<Action>) {
        let place = self.place(&id);
        self.state = State::Confirming { destination_id: id };
        self.say(Prompt::Confirm { place }, Mode::Always, out);
    }

    /// "Take me to X": confirm one, ask between several, or say it is unknown.
    fn resolve(&mut self, target: &str, out: &mut Vec<Action>) {
        match self.matcher.match_target(target) {
            MatchResult::One(id) => self.confirm(id, out),
            MatchResult::Ambiguous(ids) => self.ask_choice(ids, out),
            MatchResult::None { suggestions } => {
                self.state = State::Ready;
                let suggestions = suggestions.iter().map(|id| self.place(id)).collect();
                self.say(
                    Prompt::UnknownPlace {
                        heard: target.to_string(),
                        suggestions,
                    },
                    Mode::Always,
                    out,
                );
            }
        }
    }

    /// "Nearest restroom": let the planner pick by walking distance.
    fn find_nearest(&mut self, category: Category, out: &mut Vec<Action>) {
        let mut goals: Vec<String> = self
            .destinations
            .iter()
            .filter(|d| d.category == category)
            .map(|d| d.id.clone())
            .collect();
        goals.sort();
        if goals.is_empty() {
            self.state = State::Ready;
            self.say(Prompt::NoneOfCategory { category }, Mode::Always, out);
            return;
        }
        self.state = State::FindingNearest { category };
        self.request_plan(goals, out);
    }

    /// Plans now from a fresh pose, or asks the wearer to stop and plans when one comes.
    fn request_plan(&mut self, goals: Vec<String>, out: &mut Vec<Action>) {
        match self.fresh_pose() {
            Some(p) => out.push(Action::Plan {
                from: p.world_from_base,
                goals,
            }),
            None => {
                self.pending_plan = Some(goals);
                self.start_search(out);
            }
        }
    }

    fn cancel(&mut self, out: &mut Vec<Action>) {
        let active = self.guiding();
        self.reset_activity();
        self.state = State::Ready;
        self.say(Prompt::Cancelled, Mode::Always, out);
        if active {
            out.push(Action::Finished);
        }
    }

    /// "Repeat": the current instruction during guidance, else the last prompt.
    fn repeat(&mut self, out: &mut Vec<Action>) {
        let current = self
            .guidance
            .as_ref()
            .filter(|g| !g.replanning)
            .and_then(|g| g.current);
        let prompt = match current {
            Some(Instruction::Rotate { angle_rad }) => Some(turn_prompt(angle_rad)),
            Some(Instruction::Straight { distance_m }) => Some(Prompt::GoStraight { distance_m }),
            // Guidance stores bears and corner turns as walking on (`guide_step`).
            Some(Instruction::Arrive | Instruction::Bear { .. } | Instruction::Turn { .. })
            | None => self.last_prompt.clone(),
        };
        self.say(prompt.unwrap_or(Prompt::WhereTo), Mode::Always, out);
    }

    /// No route to `destination_id`: say so calmly and be ready for a new request.
    fn route_failed(&mut self, destination_id: &str, out: &mut Vec<Action>) {
        let place = self.place(destination_id);
        self.reset_activity();
        self.say(
            Prompt::NoRoute {
                target: Target::Place(place),
            },
            Mode::Always,
            out,
        );
        self.state = State::Ready;
    }

    fn where_am_i(&mut self, out: &mut Vec<Action>) {
        let Some(pose) = self.fresh_pose().copied() else {
            return self.say(Prompt::PositionUnknown, Mode::Always, out);
        };
        let p = position(&pose.world_from_base);
        let nearest = self
            .destinations
            .iter()
            .min_by(|a, b| (a.position - p).norm().total_cmp(&(b.position - p).norm()));
        let prompt = match nearest {
            Some(d) => {
                let (a, distance_m) = Relative::bearing(&pose.world_from_base, d.position);
                Prompt::WhereAmI {
                    place: Place::from(d),
                    direction: Relative::from_angle(a),
                    distance_m,
                }
            }
            None => Prompt::NothingNearby,
        };
        self.say(prompt, Mode::Always, out);
    }

    /// "What is around me": the places within [`DialogConfig::around_radius_m`], nearest
    /// first (at most four), each with its clock direction.
    fn around_me(&mut self, out: &mut Vec<Action>) {
        let Some(pose) = self.fresh_pose().copied() else {
            return self.say(Prompt::PositionUnknown, Mode::Always, out);
        };
        let mut near: Vec<(Place, u8, f64)> = self
            .destinations
            .iter()
            .filter_map(|d| {
                let (a, dist) = Relative::bearing(&pose.world_from_base, d.position);
                (dist <= self.config.around_radius_m)
                    .then(|| (Place::from(d), crate::prompt::clock_hour(a), dist))
            })
            .collect();
        near.sort_by(|a, b| a.2.total_cmp(&b.2));
        near.truncate(4);
        self.say(Prompt::Around { places: near }, Mode::Always, out);
    }

    /// Speak faster or slower, louder or quieter, with more or less detail.
    fn change_voice(&mut self, change: VoiceChange, out: &mut Vec<Action>) {
        let step = |v: &mut i32, by: i32, lo: i32, hi: i32| {
            let next = (*v + by).clamp(lo, hi);
            let changed = next != *v;
            *v = next;
            changed
        };
        let changed = match change {
            VoiceChange::Faster => step(&mut self.rate_step, 1, -RATE_STEPS, RATE_STEPS),
            VoiceChange::Slower => step(&mut self.rate_step, -1, -RATE_STEPS, RATE_STEPS),
            VoiceChange::Louder => step(
                &mut self.volume_step,
                1,
                -VOLUME_STEPS_DOWN,
                VOLUME_STEPS_UP,
            ),
            VoiceChange::Quieter => step(
                &mut self.volume_step,
                -1,
                -VOLUME_STEPS_DOWN,
                VOLUME_STEPS_UP,
            ),
            VoiceChange::MoreDetail | VoiceChange::LessDetail => {
                let want = if change == VoiceChange::MoreDetail {
                    Verbosity::Novice
                } else {
                    Verbosity::Expert
                };
                let changed = self.config.verbosity != want;
                self.config.verbosity = want;
                self.phraser = Phraser::new(self.config.units, want).with_turns(self.config.turns);
                changed
            }
        };
        self.say(Prompt::VoiceSet { change, changed }, Mode::Always, out);
    }

    /// "Pause guidance": stand still, no movement prompts until "resume".
    fn pause(&mut self, out: &mut Vec<Action>) {
        if self.guidance.is_none() {
            return self.say(Prompt::NotGuiding, Mode::Always, out);
        }
        self.halt(Prompt::Paused, out);
    }

    /// Guidance waits, the wearer standing still, until "resume guidance" ("pause
    /// guidance" and "stop" during guidance, each with its own words).
    fn halt(&mut self, prompt: Prompt, out: &mut Vec<Action>) {
        self.paused = true;
        self.say(prompt, Mode::Always, out);
    }

    /// "Resume guidance": the current instruction afresh, from a fresh pose.
    fn resume(&mut self, out: &mut Vec<Action>) {
        if self.guidance.is_none() {
            self.paused = false;
            return self.say(Prompt::NotGuiding, Mode::Always, out);
        }
        self.paused = false;
        self.blocked_retries = 0;
        if let Some(g) = &mut self.guidance {
            g.told = None;
        }
        self.say(Prompt::Resumed, Mode::Always, out);
        self.start_or_search(out);
    }

    fn how_far(&mut self, out: &mut Vec<Action>) {
        let Some(g) = self.guidance.as_ref() else {
            return self.say(Prompt::NotGuiding, Mode::Always, out);
        };
        let distance_m = match self.pose {
            Some(p) => g.guide.remaining_m(position(&p.world_from_base)),
            None => g.guide.route().length_m,
        };
        let place = self.place(&g.destination_id);
        self.say(Prompt::Remaining { place, distance_m }, Mode::Always, out);
    }
}

#[cfg(test)]
mod safety_tests {
    use super::*;

    #[test]
    fn the_defaults_are_safe() {
        DialogConfig::default().check_safety().unwrap();
    }

    #[test]
    fn limits_that_protect_the_wearer_are_refused_with_the_reason() {
        let refused = |c: DialogConfig| c.check_safety().unwrap_err();
        let e = refused(DialogConfig {
            stale_after_s: 1.5,
            ..DialogConfig::default()
        });
        assert_eq!(e.key, "[dialog] stale_after_s");
        let msg = e.to_string();
        assert!(msg.contains("1.5") && msg.contains("at most 1 s"), "{msg}");
        assert!(msg.contains("walking person"), "{msg}");
        // 1 s itself is allowed; 0, negative and NaN are not.
        DialogConfig {
            stale_after_s: 1.0,
            ..DialogConfig::default()
        }
        .check_safety()
        .unwrap();
        for v in [0.0, -1.0, f64::NAN] {
            refused(DialogConfig {
                stale_after_s: v,
                ..DialogConfig::default()
            });
        }
        assert_eq!(
            refused(DialogConfig {
                off_route_s: 30.0,
                ..DialogConfig::default()
            })
            .key,
            "[dialog] off_route_s"
        );
        let mut c = DialogConfig::default();
        c.guidance.heading_tolerance_rad = 60f64.to_radians();
        assert_eq!(refused(c).key, "[guidance] heading_tolerance_deg");
        let mut c = DialogConfig::default();
        c.guidance.arrival_radius_m = 5.0;
        assert_eq!(refused(c).key, "[guidance] arrival_radius_m");
        let mut c = DialogConfig::default();
        c.guidance.off_route_m = 10.0;
        assert_eq!(refused(c).key, "[guidance] off_route_m");
    }
}
