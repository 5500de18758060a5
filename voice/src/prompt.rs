//! What the dialog wants said, as data.
//!
//! A [`Prompt`] carries meaning and numbers (metres, radians), never English; the
//! [`crate::phrasing::Phraser`] turns it into a sentence. Each prompt has a
//! [`Priority`] (safety before guidance before information) for the speech queue, and
//! a [`Motion`] that says what a walker who obeys it does (used by the simulator).

use nalgebra::Point2;
use waymark_maps::angle;
use waymark_maps::destination::{Category, Destination};
use waymark_maps::pose::{Pose2, heading, position};

/// A destination as a prompt names it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Place {
    /// Destination id.
    pub id: String,
    /// Display name, e.g. `Room 104`.
    pub name: String,
    /// How to say the name when it differs from the spelling.
    pub pronunciation: Option<String>,
}

impl Place {
    /// The text to speak: the pronunciation when there is one, else the name.
    pub fn spoken(&self) -> &str {
        self.pronunciation.as_deref().unwrap_or(&self.name)
    }
}

impl From<&Destination> for Place {
    fn from(d: &Destination) -> Self {
        Self {
            id: d.id.clone(),
            name: d.name.clone(),
            pronunciation: d.pronunciation.clone(),
        }
    }
}

/// A change to how waymark speaks, asked for by voice.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum VoiceChange {
    /// "Speak faster".
    Faster,
    /// "Speak slower".
    Slower,
    /// "Louder".
    Louder,
    /// "Quieter".
    Quieter,
    /// "More detail": landmarks, reassurance, hints.
    MoreDetail,
    /// "Less detail": turns and arrival only.
    LessDetail,
}

/// Left or right.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Side {
    /// Counter-clockwise, seen from above.
    Left,
    /// Clockwise, seen from above.
    Right,
}

/// Where something is relative to the wearer's heading, in eight sectors of 45°.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Relative {
    /// Within 22.5° of straight ahead.
    Ahead,
    /// 22.5°–67.5° to the left.
    AheadLeft,
    /// 67.5°–112.5° to the left.
    Left,
    /// 112.5°–157.5° to the left.
    BehindLeft,
    /// Within 22.5° of straight behind.
    Behind,
    /// 112.5°–157.5° to the right.
    BehindRight,
    /// 67.5°–112.5° to the right.
    Right,
    /// 22.5°–67.5° to the right.
    AheadRight,
}

/// The clock direction of a bearing relative to the heading (radians, left positive): 12
/// straight ahead, 3 to the right, 9 to the left.
pub fn clock_hour(relative_rad: f64) -> u8 {
    let hours = (-angle::normalize(relative_rad).to_degrees() / 30.0).round() as i64;
    match hours.rem_euclid(12) {
        0 => 12,
        h => h as u8,
    }
}

impl Relative {
    /// The sector of a bearing relative to the heading (radians, left positive).
    pub fn from_angle(relative_rad: f64) -> Self {
        let deg = angle::normalize(relative_rad).to_degrees();
        let a = deg.abs();
        let left = deg > 0.0;
        match a {
            a if a <= 22.5 => Relative::Ahead,
            a if a <= 67.5 => pick(left, Relative::AheadLeft, Relative::AheadRight),
            a if a <= 112.5 => pick(left, Relative::Left, Relative::Right),
            a if a <= 157.5 => pick(left, Relative::BehindLeft, Relative::BehindRight),
            _ => Relative::Behind,
        }
    }

    /// The quadrant of a bearing relative to the heading: ahead, left, behind or right
    /// (90° each). Used on arrival, where "on your right" is what a door is.
    pub fn quadrant(relative_rad: f64) -> Self {
        let deg = angle::normalize(relative_rad).to_degrees();
        match deg {
            d if d.abs() <= 45.0 => Relative::Ahead,
            d if d.abs() >= 135.0 => Relative::Behind,
            d if d > 0.0 => Relative::Left,
            _ => Relative::Right,
        }
    }

    /// The bearing of `target` relative to the heading of `from` (radians, left
    /// positive) and its distance (metres).
    pub fn bearing(from: &Pose2, target: Point2<f64>) -> (f64, f64) {
        let d = target - position(from);
        let distance = d.norm();
        if distance < 1e-9 {
            return (0.0, 0.0);
        }
        (angle::difference(d.y.atan2(d.x), heading(from)), distance)
    }

    /// The side of a sector: left, right, or none when ahead or behind.
    pub fn side(self) -> Option<Side> {
        match self {
            Relative::AheadLeft | Relative::Left | Relative::BehindLeft => Some(Side::Left),
            Relative::AheadRight | Relative::Right | Relative::BehindRight => Some(Side::Right),
            Relative::Ahead | Relative::Behind => None,
        }
    }
}

fn pick<T>(left: bool, l: T, r: T) -> T {
    if left { l } else { r }
}

/// What a route or a question is about: a named place, or the nearest of a category.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Target {
    /// A named place.
    Place(Place),
    /// The nearest place of a category.
    Nearest(Category),
}

/// How urgent a prompt is. Ordered: `Safety > Guidance > Information`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Priority {
    /// Answers, questions and descriptions; may wait or be dropped.
    Information,
    /// Turn-by-turn guidance.
    Guidance,
    /// Stop now: interrupts anything.
    Safety,
}

/// How far a wearer veers on "Bear left." (radians, 20°): what the simulated walker does,
/// and what the dialog assumes when it picks the words.
pub const BEAR_RAD: f64 = 0.349;
/// How far a wearer veers on "Bear left a little." (radians, 10°).
pub const BEAR_SLIGHT_RAD: f64 = 0.175;

/// What a walker who obeys a prompt does.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Motion {
    /// Rotate in place, counter-clockwise.
    TurnLeft,
    /// Rotate in place, clockwise.
    TurnRight,
    /// Walk straight ahead.
    Walk,
    /// Stand still.
    Halt,
    /// Keep walking (or standing) and veer by this angle (radians, left positive).
    Veer {
        /// Signed angle, radians.
        angle_rad: f64,
    },
    /// Turn on the spot by about this angle (radians, left positive), then go on as
    /// before: walk on if walking.
    TurnBy {
        /// Signed angle, radians.
        angle_rad: f64,
    },
}

/// A device of the rig whose failure the wearer is told about.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Device {
    /// The turret camera: no frames.
    Camera,
    /// The camera turret: its serial port vanished or it went silent.
    Turret,
    /// The microphone: its stream failed (unplugged, taken by another program). The
    /// wearer cannot be heard, so cannot say "stop": movement prompts stop too.
    Microphone,
    /// The loudspeaker or headset: its stream failed. Nothing can be said while it is
    /// gone (its "stopped" prompt is dropped, not heard); movement prompts stop, and
    /// "Sound working again." is the first thing heard when it is back.
    Speaker,
}

/// Everything the dialog can say, as data. [`crate::phrasing::Phraser::say`] words it.
#[derive(Clone, Debug, PartialEq)]
pub enum Prompt {
    /// "Where would you like to go?"
    WhereTo,
    /// "Room 104. Shall I take you there? Say yes or no."
    Confirm {
        /// The place understood.
        place: Place,
    },
    /// "The nearest restroom is west restroom, about 25 metres. Shall I take you there?"
    ConfirmNearest {
        /// The category asked for.
        category: Category,
        /// The nearest place of it by walking distance.
        place: Place,
        /// Walking distance, metres.
        distance_m: f64,
    },
    /// "Did you mean room 101 or room 110?"
    Choose {
        /// The close matches, in the order offered ("the first one" is `places[0]`).
        places: Vec<Place>,
    },
    /// "I don't know room 111. Places with similar names: room 110, room 101."
    UnknownPlace {
        /// What was heard, normalised.
        heard: String,
        /// Places with similar names, best first (may be empty).
        suggestions: Vec<Place>,
    },
    /// "I don't know of any restroom here."
    NoneOfCategory {
        /// The category asked for.
        category: Category,
    },
    /// "Room 104 is about 20 metres away." (when guidance starts)
    RouteSummary {
        /// The destination.
        place: Place,
        /// Route length, metres.
        distance_m: f64,
    },
    /// "Turn slowly left." / "Turn around slowly, to your left."
    Turn {
        /// Which way to turn.
        side: Side,
        /// More than 135° to turn.
        around: bool,
    },
    /// "Stop." (the turn is done)
    Stop,
    /// "Go straight, about 6 metres."
    GoStraight {
        /// Distance to the next waypoint, metres.
        distance_m: f64,
    },
    /// "Keep going, about 4 metres." (novice reassurance on long straight legs)
    KeepGoing {
        /// Distance still to walk on this leg, metres.
        distance_m: f64,
    },
    /// "Room 105 is on your left." (novice landmark while walking past)
    Passing {
        /// The place passed.
        place: Place,
        /// Which side it is on.
        side: Side,
    },
    /// "You have arrived at room 104. It is on your right."
    Arrived {
        /// The destination.
        place: Place,
        /// Where the place is relative to the wearer's heading; `None` when the wearer
        /// stands on it.
        side: Option<Relative>,
        /// Spoken to novices after arrival.
        description: Option<String>,
    },
    /// "You are off the route. Finding a new way."
    OffRoute,
    /// "Something is in the way. Please stand still, I am finding a way around it." (a
    /// wearer told to walk who stays put, twice at one place)
    Blocked,
    /// "I cannot find a way around it. Please stand still and ask someone nearby for
    /// help. Say resume guidance to try again, or cancel to end the route." (blocked again
    /// after two new routes; guidance pauses)
    StillBlocked,
    /// "Please stop, I am looking for a marker."
    LookingForMarker,
    /// "I still cannot see a marker. Please turn slowly to your left, on the spot, until
    /// I say stop." (a long search while standing; see `search_turn_after_s`). Not a
    /// movement prompt: it moves the wearer nowhere, so it may be said without a pose.
    TurnToFindMarker,
    /// "I cannot find where you are. Please stand still and ask someone nearby for help,
    /// or say cancel to end the route." (a search that turning did not end)
    StillLost,
    /// "Marker found." (followed by the current instruction)
    MarkerFound,
    /// "The camera has stopped. Please stand still." (said once per fault; no movement
    /// prompt until the device works again)
    DeviceStopped {
        /// The device that failed.
        device: Device,
    },
    /// "Camera working again." (guidance goes on from the next fresh pose)
    DeviceWorking {
        /// The device that is back.
        device: Device,
    },
    /// "I cannot load the map of this building yet. Please wait, or ask for help." (at
    /// start-up, the map store unreachable; said once, the map is asked for again)
    MapWaiting,
    /// "I cannot use the map of this building. Please ask for help." (at start-up, the
    /// map is missing from the store or broken; the program ends)
    MapUnusable,
    /// "Guidance cancelled."
    Cancelled,
    /// "Sorry, I didn't catch that."
    NotUnderstood,
    /// "Did you say room one oh three?" (a plausible request heard without certainty)
    DidYouSay {
        /// The place the best guess names.
        place: Place,
    },
    /// After two misses in a row: "Sorry, I still didn't catch that. You can say a room,
    /// like room one oh four, or ask for the nearest restroom or exit."
    Offer {
        /// An example place to say (the first room, if any).
        example: Option<Place>,
        /// Kinds of place the building has, to ask for the nearest of.
        categories: Vec<Category>,
    },
    /// After three misses or more: "Sorry, I didn't catch that. Say help for what you can
    /// say."
    SayHelp,
    /// "Around you: room 103 at 10 o'clock, about 2 metres; …" (what is around me)
    Around {
        /// The places within reach, nearest first: the place, its clock direction (12 is
        /// straight ahead, 3 to the right) and its distance in metres.
        places: Vec<(Place, u8, f64)>,
    },
    /// How waymark speaks changed ("Speaking faster."), or cannot change further.
    VoiceSet {
        /// What changed.
        change: VoiceChange,
        /// False when already at the limit ("That is as fast as I can speak.").
        changed: bool,
    },
    /// "Guidance paused. Say resume when you are ready." (the wearer stands still)
    Paused,
    /// "Stopped. Please stand still. Say resume guidance to go on, or cancel to end the
    /// route." ("stop" during guidance)
    Stopped,
    /// "Resuming guidance."
    Resumed,
    /// "You are near room 103. It is ahead on your left, about 2 metres."
    WhereAmI {
        /// The nearest place by straight-line distance.
        place: Place,
        /// Where it is relative to the wearer's heading.
        direction: Relative,
        /// Straight-line distance, metres.
        distance_m: f64,
    },
    /// "I don't know where you are yet. I am looking for a marker."
    PositionUnknown,
    /// "I don't know any places near you." (where am I, with no destinations)
    NothingNearby,
    /// "I cannot find a way to room 104 from here."
    NoRoute {
        /// Where the route was to go.
        target: Target,
    },
    /// "Room 104 is about 12 metres away." (how far)
    Remaining {
        /// The destination.
        place: Place,
        /// Remaining walking distance, metres.
        distance_m: f64,
    },
    /// "You are not being guided. Where would you like to go?"
    NotGuiding,
    /// "You are being guided to room 104. Say cancel first."
    Busy {
        /// The current destination.
        place: Place,
    },
    /// What the wearer can say now.
    Help {
        /// True during guidance.
        guiding: bool,
    },
    /// "Bear left." / "Bear right a little." — a correction taken walking: the wearer
    /// veers by about [`BEAR_RAD`] ([`BEAR_SLIGHT_RAD`] "a little") and keeps walking.
    Bear {
        /// Which way to veer.
        side: Side,
        /// "A little".
        slight: bool,
    },
    /// "Turn left, about 90 degrees." / "Turn to your 9 o'clock." — a turn taken walking
    /// (a corner of the route): the wearer turns by about the angle and walks on.
    TurnBy {
        /// The angle as said (a multiple of the phrasing's step), radians, left positive.
        angle_rad: f64,
    },
    /// "In 3 metres, turn left." — the next corner, announced ahead of it.
    TurnAhead {
        /// Walking distance to the corner, metres.
        distance_m: f64,
        /// The change of direction there, radians, left positive.
        angle_rad: f64,
    },
}

impl Prompt {
    /// How urgent the prompt is. Every prompt that tells the wearer to stand still
    /// ([`Motion::Halt`]: "Stop.", the marker search, off route, arrival, cancel, no
    /// route) is Safety: it must not wait behind a sentence that is playing while the
    /// wearer walks on. So are the corrections taken walking — a bear (said only when
    /// the wearer would otherwise leave the corridor within a few steps) and a turn at a
    /// corner (late, it walks the wearer past the corner): they cut an answer that plays.
    pub fn priority(&self) -> Priority {
        if matches!(
            self.motion(),
            Some(Motion::Halt | Motion::Veer { .. } | Motion::TurnBy { .. })
        ) {
            return Priority::Safety;
        }
        match self {
            Prompt::Turn { .. }
            | Prompt::GoStraight { .. }
            | Prompt::KeepGoing { .. }
            | Prompt::TurnToFindMarker
            | Prompt::MarkerFound
            | Prompt::DeviceWorking { .. }
            | Prompt::RouteSummary { .. }
            | Prompt::TurnAhead { .. } => Priority::Guidance,
            // Answers to what the wearer asked: they come before landmarks and other
            // information, which wait for a quiet moment while guidance flows.
            Prompt::WhereAmI { .. }
            | Prompt::PositionUnknown
            | Prompt::NothingNearby
            | Prompt::Remaining { .. }
            | Prompt::NotGuiding => Priority::Guidance,
            _ => Priority::Information,
        }
    }

    /// What a walker who obeys the prompt does; `None` when it says nothing about moving.
    pub fn motion(&self) -> Option<Motion> {
        match self {
            Prompt::Turn {
                side: Side::Left, ..
            } => Some(Motion::TurnLeft),
            Prompt::Turn {
                side: Side::Right, ..
            } => Some(Motion::TurnRight),
            Prompt::TurnToFindMarker => Some(Motion::TurnLeft),
            Prompt::GoStraight { .. } | Prompt::KeepGoing { .. } => Some(Motion::Walk),
            Prompt::Bear { side, slight } => {
                let a = if *slight { BEAR_SLIGHT_RAD } else { BEAR_RAD };
                Some(Motion::Veer {
                    angle_rad: if *side == Side::Left { a } else { -a },
                })
            }
            Prompt::TurnBy { angle_rad } => Some(Motion::TurnBy {
                angle_rad: *angle_rad,
            }),
            Prompt::Stop
            | Prompt::LookingForMarker
            | Prompt::OffRoute
            | Prompt::Blocked
            | Prompt::StillBlocked
            | Prompt::StillLost
            | Prompt::DeviceStopped { .. }
            | Prompt::Arrived { .. }
            | Prompt::Cancelled
            | Prompt::Paused
            | Prompt::Stopped
            | Prompt::NoRoute { .. } => Some(Motion::Halt),
            _ => None,
        }
    }

    /// True for prompts that ask the wearer something and wait for the answer (where
    /// to, yes or no, which one).
    pub fn expects_answer(&self) -> bool {
        matches!(
            self,
            Prompt::WhereTo
                | Prompt::Confirm { .. }
                | Prompt::ConfirmNearest { .. }
                | Prompt::Choose { .. }
                | Prompt::UnknownPlace { .. }
                | Prompt::NoneOfCategory { .. }
                | Prompt::DidYouSay { .. }
                | Prompt::Offer { .. }
        )
    }

    /// True for the arrival announcement.
    pub fn is_arrival(&self) -> bool {
        matches!(self, Prompt::Arrived { .. })
    }

    /// True for prompts that make the wearer move (turn or walk). These are never
    /// issued from a stale or lost pose. Turning on the spot to find a marker
    /// ([`Prompt::TurnToFindMarker`]) is not one: it moves the wearer nowhere, and it is
    /// said only when there is no pose.
    pub fn is_movement(&self) -> bool {
        !matches!(self, Prompt::TurnToFindMarker)
            && matches!(
                self.motion(),
                Some(
                    Motion::TurnLeft
                        | Motion::TurnRight
                        | Motion::Walk
                        | Motion::Veer { .. }
                        | Motion::TurnBy { .. }
                )
            )
    }

    /// True for instructions (turn, go straight, keep going) and turn warnings ("In 4
    /// metres, turn left."): only the newest one matters, so a newer instruction replaces
    /// one still waiting to be said, and a safety prompt drops it — a warning that waited
    /// behind other prompts would give a distance that is no longer true. Announcements
    /// ("Marker found.", the route summary, arrival) are not replaceable: they are said
    /// in order.
    pub fn is_instruction(&self) -> bool {
        self.is_movement() || matches!(self, Prompt::TurnAhead { .. })
    }

    /// True for prompts that are only true while the pose is fresh: movement prompts and
    /// "Marker found.". One that waited in the queue while the pose went stale is not
    /// said.
    pub fn needs_fresh_pose(&self) -> bool {
        self.is_movement() || matches!(self, Prompt::MarkerFound | Prompt::TurnAhead { .. })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use waymark_maps::pose::pose2;

    #[test]
    fn sectors_and_quadrants() {
        assert_eq!(Relative::from_angle(0.1), Relative::Ahead);
        assert_eq!(
            Relative::from_angle(45f64.to_radians()),
            Relative::AheadLeft
        );
        assert_eq!(Relative::from_angle(-90f64.to_radians()), Relative::Right);
        assert_eq!(Relative::from_angle(3.1), Relative::Behind);
        assert_eq!(
            Relative::from_angle(-130f64.to_radians()),
            Relative::BehindRight
        );
        assert_eq!(Relative::quadrant(-60f64.to_radians()), Relative::Right);
        assert_eq!(Relative::quadrant(100f64.to_radians()), Relative::Left);
        // Facing +x at the origin, a point at (0, -2) is on the right, 2 m away.
        let (a, d) = Relative::bearing(&pose2(0.0, 0.0, 0.0), Point2::new(0.0, -2.0));
        assert_eq!(Relative::quadrant(a), Relative::Right);
        assert!((d - 2.0).abs() < 1e-12);
    }

    #[test]
    fn priorities_and_motions() {
        assert!(Prompt::Stop.priority() > Prompt::GoStraight { distance_m: 3.0 }.priority());
        // Whatever halts the wearer cannot wait behind a sentence that plays.
        assert_eq!(Prompt::Cancelled.priority(), Priority::Safety);
        assert_eq!(
            Prompt::Arrived {
                place: Place {
                    id: "r".into(),
                    name: "R".into(),
                    pronunciation: None
                },
                side: None,
                description: None
            }
            .priority(),
            Priority::Safety
        );
        assert!(Prompt::GoStraight { distance_m: 3.0 }.priority() > Prompt::WhereTo.priority());
        assert_eq!(
            Prompt::Turn {
                side: Side::Left,
                around: true
            }
            .motion(),
            Some(Motion::TurnLeft)
        );
        assert_eq!(Prompt::LookingForMarker.motion(), Some(Motion::Halt));
        assert_eq!(Prompt::WhereTo.motion(), None);
        assert!(Prompt::KeepGoing { distance_m: 4.0 }.is_movement());
        assert!(!Prompt::Stop.is_movement());
        // Calm guidance: a bear is taken walking, a corner turn by an angle; a warning
        // moves nobody but is only true for a fresh pose.
        let bear = Prompt::Bear {
            side: Side::Right,
            slight: true,
        };
        assert_eq!(
            bear.motion(),
            Some(Motion::Veer {
                angle_rad: -BEAR_SLIGHT_RAD
            })
        );
        assert!(bear.is_movement() && bear.priority() == Priority::Safety);
        let turn = Prompt::TurnBy { angle_rad: 1.5 };
        assert_eq!(turn.motion(), Some(Motion::TurnBy { angle_rad: 1.5 }));
        assert!(turn.is_movement());
        let ahead = Prompt::TurnAhead {
            distance_m: 3.0,
            angle_rad: 1.5,
        };
        assert!(!ahead.is_movement() && ahead.needs_fresh_pose());
        assert_eq!(ahead.motion(), None);
    }
}
