//! The one place where English lives.
//!
//! [`Phraser::say`] turns a [`Prompt`] into a short, calm sentence. Distances are
//! rounded the way people say them (never "5.73 metres"): below 10 to the nearest
//! whole unit (at least 1, and "1 metre" is singular), from 10 to 50 to the nearest 5,
//! above that to the nearest 10. The rule applies to the number in the wearer's unit:
//! metres, feet (0.3048 m exactly) or their own steps.

use serde::{Deserialize, Serialize};
use waymark_maps::destination::Category;

use crate::intent::category_words;
use crate::prompt::{Device, Place, Prompt, Relative, Side, Target, VoiceChange};

/// One foot in metres, exactly (international foot).
pub const FOOT_M: f64 = 0.3048;

/// The unit distances are spoken in.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Units {
    /// Metres.
    #[default]
    #[serde(alias = "meters")]
    Metres,
    /// Feet (0.3048 m).
    Feet,
    /// The wearer's own steps.
    Steps {
        /// Length of one step, metres (typically 0.6–0.8).
        step_length_m: f64,
    },
}

/// How much is said.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Verbosity {
    /// For first-time users: landmarks, reassurance on long straight legs, hints
    /// ("Say yes or no.") and arrival descriptions.
    #[default]
    Novice,
    /// Only turns and arrival; no reassurance, landmarks or hints.
    Expert,
}

/// How a turn taken walking is said (`[dialog] turns`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum TurnWords {
    /// "Turn left, about 90 degrees." (to the nearest 15°).
    #[default]
    Degrees,
    /// "Turn to your 9 o'clock." (to the nearest hour, 30°; 12 o'clock is straight ahead).
    Clock,
}

impl TurnWords {
    /// The step a turn's angle is said in, radians (15° or 30°).
    pub fn step_rad(self) -> f64 {
        match self {
            TurnWords::Degrees => 15f64.to_radians(),
            TurnWords::Clock => 30f64.to_radians(),
        }
    }

    /// A turn's angle as it will be said: to the step, rounded up from a quarter of a
    /// step above the one below (80° is "about 90", 77° "about 75"), at least one step, at
    /// most 180° (radians, left positive). People turn less than they are told to (the
    /// simulated walker by a tenth), so of two steps the larger is said unless the
    /// angle lies close to the smaller.
    pub fn said_rad(self, angle_rad: f64) -> f64 {
        let step = self.step_rad();
        let n = (angle_rad.abs() / step + 0.25)
            .round()
            .clamp(1.0, (180.0f64 / step.to_degrees()).round());
        n * step * if angle_rad < 0.0 { -1.0 } else { 1.0 }
    }
}

/// Words prompts. The only place in waymark that knows English.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Phraser {
    /// The unit for distances.
    pub units: Units,
    /// How much is said.
    pub verbosity: Verbosity,
    /// How turns taken walking are said.
    pub turns: TurnWords,
}

/// Rounds a distance (already in the spoken unit) the way it is said: below 10 to
/// the nearest 1 (at least 1), 10–50 to the nearest 5, above 50 to the nearest 10.
pub fn round_spoken(value: f64) -> u64 {
    if !value.is_finite() || value < 0.0 {
        return 1;
    }
    let step = if value < 9.5 {
        1.0
    } else if value < 50.0 {
        5.0
    } else {
        10.0
    };
    // In range and non-negative: the cast cannot wrap.
    ((value / step).round() * step).max(1.0) as u64
}

/// First words of names that are common nouns, lowercased in mid-sentence ("arrived at
/// room 104"); other names keep their capitals ("arrived at Doctor Lee's office").
const COMMON_FIRST_WORDS: &[&str] = &[
    "room",
    "restroom",
    "rest",
    "toilet",
    "toilets",
    "bathroom",
    "washroom",
    "water",
    "drinking",
    "fountain",
    "exit",
    "main",
    "front",
    "back",
    "side",
    "rear",
    "emergency",
    "elevator",
    "elevators",
    "lift",
    "stairs",
    "staircase",
    "stairway",
    "stairwell",
    "fire",
    "office",
    "lab",
    "laboratory",
    "kitchen",
    "conference",
    "meeting",
    "lobby",
    "entrance",
    "reception",
    "cafeteria",
    "library",
    "classroom",
    "lecture",
    "men's",
    "women's",
    "mens",
    "womens",
    "ladies",
    "accessible",
    "north",
    "south",
    "east",
    "west",
    "staff",
    "student",
    "computer",
    "printer",
    "copy",
    "mail",
    "break",
    "storage",
    "server",
    "study",
    "waiting",
    "information",
    "security",
    "hall",
    "hallway",
    "corridor",
    "door",
    "desk",
    "vending",
    "coffee",
];

fn capitalize(s: &str) -> String {
    let mut c = s.chars();
    match c.next() {
        Some(f) => f.to_uppercase().chain(c).collect(),
        None => String::new(),
    }
}

/// True when a name is made of common nouns ("water fountain", "west restroom"): such a
/// name is lowercased in mid-sentence and takes "the", unless it ends in a number
/// ("room 104" is said without an article). Other names keep their capitals and take no
/// article ("Doctor Lee's office").
fn is_common_name(spoken: &str) -> bool {
    let first = spoken
        .split_whitespace()
        .next()
        .unwrap_or("")
        .to_lowercase();
    COMMON_FIRST_WORDS.contains(&first.as_str())
}

fn ends_in_number(spoken: &str) -> bool {
    spoken
        .split_whitespace()
        .last()
        .is_some_and(|w| w.chars().next().is_some_and(|c| c.is_ascii_digit()))
}

/// A name as said in mid-sentence: "room 104", "the west restroom", "Doctor Lee's office".
/// "a", "a or b", "a, b or c".
fn list_or(items: &[&str]) -> String {
    match items {
        [] => String::new(),
        [one] => (*one).to_owned(),
        [rest @ .., last] => format!("{} or {last}", rest.join(", ")),
    }
}

fn mid(place: &Place) -> String {
    let s = place.spoken();
    if !is_common_name(s) {
        return s.to_string();
    }
    let words: Vec<String> = s
        .split_whitespace()
        .map(|w| {
            if COMMON_FIRST_WORDS.contains(&w.to_lowercase().as_str()) {
                w.to_lowercase()
            } else {
                w.to_string()
            }
        })
        .collect();
    let name = words.join(" ");
    if ends_in_number(s) {
        name
    } else {
        format!("the {name}")
    }
}

/// A name as said at the start of a sentence.
fn start(place: &Place) -> String {
    capitalize(&mid(place))
}

/// "a", "a or b", "a, b or c".
fn list(items: &[String], conjunction: &str) -> String {
    match items {
        [] => String::new(),
        [one] => one.clone(),
        [init @ .., last] => format!("{} {conjunction} {last}", init.join(", ")),
    }
}

/// Where something is, as said after "It is": "on your right", "straight ahead".
fn relative_words(r: Relative) -> &'static str {
    match r {
        Relative::Ahead => "straight ahead",
        Relative::AheadLeft => "ahead on your left",
        Relative::Left => "on your left",
        Relative::BehindLeft => "behind you on your left",
        Relative::Behind => "behind you",
        Relative::BehindRight => "behind you on your right",
        Relative::Right => "on your right",
        Relative::AheadRight => "ahead on your right",
    }
}

fn side_words(s: Side) -> &'static str {
    match s {
        Side::Left => "left",
        Side::Right => "right",
    }
}

/// True when a place's name is just its category ("Restroom"), so "the nearest
/// restroom is restroom" is not said.
fn name_is_category(place: &Place, category: Category) -> bool {
    place.spoken().trim().to_lowercase() == category_words(category)
}

/// "is" or "are" for a category ("the nearest stairs are").
fn verb(category: Category) -> &'static str {
    if category == Category::Stairs {
        "are"
    } else {
        "is"
    }
}

impl Phraser {
    /// A phraser with the given unit and verbosity.
    pub fn new(units: Units, verbosity: Verbosity) -> Self {
        Self {
            units,
            verbosity,
            turns: TurnWords::default(),
        }
    }

    /// The same phraser, saying turns taken walking in degrees or clock directions.
    pub fn with_turns(self, turns: TurnWords) -> Self {
        Self { turns, ..self }
    }

    /// "Turn left, about 90 degrees." or "Turn to your 9 o'clock."
    fn turn_by(&self, angle_rad: f64) -> String {
        let said = self.turns.said_rad(angle_rad);
        let side = if said >= 0.0 { Side::Left } else { Side::Right };
        let deg = said.abs().to_degrees().round() as u32;
        match self.turns {
            TurnWords::Degrees if deg >= 180 => {
                format!("Turn around, to your {}.", side_words(side))
            }
            TurnWords::Degrees => {
                format!("Turn {}, about {deg} degrees.", side_words(side))
            }
            TurnWords::Clock => {
                // 12 straight ahead, 3 on the right, 9 on the left.
                let hours = (said.to_degrees() / 30.0).round() as i64;
                let hour = (12 - hours).rem_euclid(12);
                let hour = if hour == 0 { 12 } else { hour };
                format!("Turn to your {hour} o'clock.")
            }
        }
    }

    /// A distance in the wearer's unit, rounded: "6 metres", "1 metre", "20 feet",
    /// "1 foot", "8 steps".
    pub fn distance(&self, metres: f64) -> String {
        let (value, one, many) = match self.units {
            Units::Metres => (metres, "metre", "metres"),
            Units::Feet => (metres / FOOT_M, "foot", "feet"),
            Units::Steps { step_length_m } => {
                let step = if step_length_m.is_finite() && step_length_m > 0.1 {
                    step_length_m
                } else {
                    0.7
                };
                (metres / step, "step", "steps")
            }
        };
        let n = round_spoken(value);
        format!("{n} {}", if n == 1 { one } else { many })
    }

    fn novice(&self) -> bool {
        self.verbosity == Verbosity::Novice
    }

    /// The sentence for a prompt.
    pub fn say(&self, prompt: &Prompt) -> String {
        match prompt {
            Prompt::WhereTo => "Where would you like to go?".to_string(),
            Prompt::Confirm { place } => {
                let hint = if self.novice() { " Say yes or no." } else { "" };
                format!("{}. Shall I take you there?{hint}", start(place))
            }
            Prompt::ConfirmNearest {
                category,
                place,
                distance_m,
            } => {
                let cat = category_words(*category);
                let d = self.distance(*distance_m);
                if name_is_category(place, *category) {
                    format!(
                        "The nearest {cat} {} about {d} away. Shall I take you there?",
                        verb(*category)
                    )
                } else {
                    format!(
                        "The nearest {cat} {} {}, about {d}. Shall I take you there?",
                        verb(*category),
                        mid(place)
                    )
                }
            }
            Prompt::Choose { places } => match places.as_slice() {
                [] => self.say(&Prompt::WhereTo),
                _ => {
                    let names: Vec<String> = places.iter().map(mid).collect();
                    format!("Did you mean {}?", list(&names, "or"))
                }
            },
            Prompt::UnknownPlace { heard, suggestions } => {
                let first = if heard.trim().is_empty() {
                    "I don't know that place.".to_string()
                } else {
                    format!("I don't know {}.", heard.trim())
                };
                let names: Vec<String> = suggestions.iter().map(mid).collect();
                match names.as_slice() {
                    [] => first,
                    [one] => format!("{first} A place with a similar name: {one}."),
                    many => format!("{first} Places with similar names: {}.", many.join(", ")),
                }
            }
            Prompt::NoneOfCategory { category } => {
                format!("I don't know of any {} here.", category_words(*category))
            }
            Prompt::RouteSummary { place, distance_m }
            | Prompt::Remaining { place, distance_m } => {
                format!(
                    "{} is about {} away.",
                    start(place),
                    self.distance(*distance_m)
                )
            }
            Prompt::Turn { side, around } => {
                if *around {
                    format!("Turn around slowly, to your {}.", side_words(*side))
                } else {
                    format!("Turn slowly {}.", side_words(*side))
                }
            }
            Prompt::Stop => "Stop.".to_string(),
            Prompt::GoStraight { distance_m } => {
                format!("Go straight, about {}.", self.distance(*distance_m))
            }
            Prompt::KeepGoing { distance_m } => {
                format!("Keep going, about {}.", self.distance(*distance_m))
            }
            Prompt::Passing { place, side } => {
                format!("{} is on your {}.", start(place), side_words(*side))
            }
            Prompt::Arrived {
                place,
                side,
                description,
            } => {
                let mut s = format!("You have arrived at {}.", mid(place));
                if let Some(r) = side {
                    s.push_str(&format!(" It is {}.", relative_words(*r)));
                }
                if self.novice()
                    && let Some(d) = description
                        .as_deref()
                        .map(str::trim)
                        .filter(|d| !d.is_empty())
                {
                    s.push(' ');
                    s.push_str(d);
                    if !d.ends_with(['.', '!', '?']) {
                        s.push('.');
                    }
                }
                s
            }
            Prompt::OffRoute => "You are off the route. Finding a new way.".to_string(),
            Prompt::Blocked => {
                "Something is in the way. Please stand still, I am finding a way around it."
                    .to_string()
            }
            Prompt::StillBlocked => "I cannot find a way around it. Please stand still and \
                ask someone nearby for help. Say resume guidance to try again, or cancel to \
                end the route."
                .to_string(),
            Prompt::LookingForMarker => "Please stop, I am looking for a marker.".to_string(),
            Prompt::StillLost => "I cannot find where you are. Please stand still and ask \
                someone nearby for help, or say cancel to end the route."
                .to_string(),
            Prompt::TurnToFindMarker => "I still cannot see a marker. Please turn slowly to \
                your left, on the spot, until I say stop."
                .to_string(),
            Prompt::MarkerFound => "Marker found.".to_string(),
            Prompt::DeviceStopped { device } => match device {
                Device::Camera => "The camera has stopped. Please stand still.".to_string(),
                Device::Turret => {
                    "The camera turret has stopped. Please stand still.".to_string()
                }
                Device::Microphone => {
                    "The microphone has stopped. I cannot hear you. Please stand still."
                        .to_string()
                }
                Device::Speaker => "The sound has stopped. Please stand still.".to_string(),
            },
            Prompt::DeviceWorking { device } => match device {
                Device::Camera => "Camera working again.".to_string(),
                Device::Turret => "Camera turret working again.".to_string(),
                Device::Microphone => "Microphone working again.".to_string(),
                Device::Speaker => "Sound working again.".to_string(),
            },
            Prompt::MapWaiting => {
                "I cannot load the map of this building yet. Please wait, or ask for help."
                    .to_string()
            }
            Prompt::MapUnusable => {
                "I cannot use the map of this building. Please ask for help.".to_string()
            }
            Prompt::Cancelled => "Guidance cancelled.".to_string(),
            Prompt::NotUnderstood => "Sorry, I didn't catch that.".to_string(),
            Prompt::DidYouSay { place } => format!("Did you say {}?", mid(place)),
            Prompt::Offer {
                example,
                categories,
            } => {
                let mut s = String::from("Sorry, I still didn't catch that. You can say");
                if let Some(p) = example {
                    s.push_str(&format!(" a room, like {}", mid(p)));
                }
                let kinds: Vec<&str> = categories.iter().map(|c| category_words(*c)).collect();
                match (example.is_some(), kinds.as_slice()) {
                    (_, []) => {}
                    (ex, k) => {
                        s.push_str(if ex { ", or ask for the nearest " } else { " the nearest " });
                        s.push_str(&list_or(k));
                    }
                }
                if example.is_none() && categories.is_empty() {
                    s.push_str(" help");
                }
                s.push('.');
                s
            }
            Prompt::SayHelp => {
                "Sorry, I didn't catch that. Say help for what you can say.".to_string()
            }
            Prompt::Around { places } => {
                if places.is_empty() {
                    "There is no place within 5 metres of you.".to_string()
                } else {
                    let parts: Vec<String> = places
                        .iter()
                        .map(|(p, clock, d)| {
                            format!("{} at {clock} o'clock, {}", mid(p), self.distance(*d))
                        })
                        .collect();
                    format!("Around you: {}.", parts.join("; "))
                }
            }
            Prompt::VoiceSet { change, changed } => match (change, changed) {
                (VoiceChange::Faster, true) => "Speaking faster.",
                (VoiceChange::Faster, false) => "That is as fast as I can speak.",
                (VoiceChange::Slower, true) => "Speaking slower.",
                (VoiceChange::Slower, false) => "That is as slow as I can speak.",
                (VoiceChange::Louder, true) => "Louder.",
                (VoiceChange::Louder, false) => "That is as loud as I can speak.",
                (VoiceChange::Quieter, true) => "Quieter.",
                (VoiceChange::Quieter, false) => "That is as quiet as I can speak.",
                (VoiceChange::MoreDetail, true) => {
                    "More detail: I will tell you about places you pass."
                }
                (VoiceChange::MoreDetail, false) => "I am already telling you everything.",
                (VoiceChange::LessDetail, true) => "Less detail: turns and arrival only.",
                (VoiceChange::LessDetail, false) => "I am already saying only what you need.",
            }
            .to_string(),
            Prompt::Paused => "Guidance paused. Please stand still. Say resume when you are ready.".to_string(),
            Prompt::Stopped => "Stopped. Please stand still. Say resume guidance to go on, or cancel to end the route.".to_string(),
            Prompt::Resumed => "Resuming guidance.".to_string(),
            Prompt::WhereAmI {
                place,
                direction,
                distance_m,
            } => {
                if *distance_m < 0.75 {
                    format!("You are at {}.", mid(place))
                } else {
                    format!(
                        "You are near {}. It is {}, about {}.",
                        mid(place),
                        relative_words(*direction),
                        self.distance(*distance_m)
                    )
                }
            }
            Prompt::PositionUnknown => {
                "I don't know where you are yet. I am looking for a marker.".to_string()
            }
            Prompt::NothingNearby => "I don't know any places near you.".to_string(),
            Prompt::NoRoute { target } => match target {
                Target::Place(place) => {
                    format!("I cannot find a way to {} from here.", mid(place))
                }
                Target::Nearest(category) => format!(
                    "I cannot find a way to the nearest {} from here.",
                    category_words(*category)
                ),
            },
            Prompt::NotGuiding => {
                "You are not being guided. Where would you like to go?".to_string()
            }
            Prompt::Busy { place } => {
                format!("You are being guided to {}. Say cancel first.", mid(place))
            }
            Prompt::Help { guiding: true } => {
                "You can say: stop, repeat, how far, where am I, what is around me, pause guidance, speak faster or slower, louder or quieter, or cancel."
                    .to_string()
            }
            Prompt::Help { guiding: false } => {
                "You can say: take me to, and a place; nearest restroom; where am I; what is around me; speak faster or slower; louder or quieter; more or less detail; or repeat."
                    .to_string()
            }
            Prompt::Bear { side, slight } => {
                let little = if *slight { " a little" } else { "" };
                format!("Bear {}{little}.", side_words(*side))
            }
            Prompt::TurnBy { angle_rad } => self.turn_by(*angle_rad),
            Prompt::TurnAhead {
                distance_m,
                angle_rad,
            } => {
                let side = side_words(if *angle_rad >= 0.0 {
                    Side::Left
                } else {
                    Side::Right
                });
                let how = if angle_rad.abs() >= 150f64.to_radians() {
                    "turn around".to_string()
                } else if angle_rad.abs() < 60f64.to_radians() {
                    format!("turn slightly {side}")
                } else {
                    format!("turn {side}")
                };
                format!("In {}, {how}.", self.distance(*distance_m))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn place(name: &str) -> Place {
        Place {
            id: name.to_lowercase().replace(' ', "-"),
            name: name.into(),
            pronunciation: None,
        }
    }

    fn metres() -> Phraser {
        Phraser::default()
    }

    #[test]
    fn rounding_rule() {
        assert_eq!(round_spoken(5.73), 6);
        assert_eq!(round_spoken(0.2), 1);
        assert_eq!(round_spoken(1.4), 1);
        assert_eq!(round_spoken(9.4), 9);
        assert_eq!(round_spoken(9.6), 10);
        assert_eq!(round_spoken(12.4), 10);
        assert_eq!(round_spoken(12.6), 15);
        assert_eq!(round_spoken(23.0), 25);
        assert_eq!(round_spoken(49.0), 50);
        assert_eq!(round_spoken(54.0), 50);
        assert_eq!(round_spoken(56.0), 60);
        assert_eq!(round_spoken(f64::NAN), 1);
    }

    #[test]
    fn distances_in_metres_feet_and_steps() {
        let m = metres();
        assert_eq!(m.distance(5.73), "6 metres");
        assert_eq!(m.distance(0.4), "1 metre");
        assert_eq!(m.distance(1.2), "1 metre");
        assert_eq!(m.distance(23.0), "25 metres");
        assert_eq!(m.distance(73.0), "70 metres");
        let ft = Phraser::new(Units::Feet, Verbosity::Novice);
        // 0.3048 exactly: 3.048 m is 10 ft; NavCog's 0.3024 would make it 10.08.
        assert_eq!(ft.distance(3.048), "10 feet");
        assert_eq!(ft.distance(0.3048), "1 foot");
        assert_eq!(ft.distance(2.0), "7 feet"); // 6.56 ft
        // 2.88 m is 9.45 ft → "9 feet"; NavCog's 0.3024 gives 9.52 → "10 feet".
        assert_eq!(ft.distance(2.88), "9 feet");
        assert_eq!(ft.distance(7.5), "25 feet"); // 24.6 ft
        assert!((FOOT_M - 0.3048).abs() < 1e-15);
        let st = Phraser::new(
            Units::Steps {
                step_length_m: 0.75,
            },
            Verbosity::Novice,
        );
        assert_eq!(st.distance(6.0), "8 steps");
        assert_eq!(st.distance(0.5), "1 step");
        assert_eq!(st.distance(15.0), "20 steps");
    }

    #[test]
    fn phrases() {
        let p = metres();
        let r104 = place("Room 104");
        assert_eq!(p.say(&Prompt::WhereTo), "Where would you like to go?");
        assert_eq!(
            p.say(&Prompt::Confirm {
                place: r104.clone()
            }),
            "Room 104. Shall I take you there? Say yes or no."
        );
        assert_eq!(
            Phraser::new(Units::Metres, Verbosity::Expert).say(&Prompt::Confirm {
                place: r104.clone()
            }),
            "Room 104. Shall I take you there?"
        );
        assert_eq!(
            p.say(&Prompt::Choose {
                places: vec![place("Room 101"), place("Room 110")]
            }),
            "Did you mean room 101 or room 110?"
        );
        assert_eq!(
            p.say(&Prompt::UnknownPlace {
                heard: "room 111".into(),
                suggestions: vec![place("Room 103"), place("Room 108")]
            }),
            "I don't know room 111. Places with similar names: room 103, room 108."
        );
        let turn = |side, around| p.say(&Prompt::Turn { side, around });
        assert_eq!(turn(Side::Left, false), "Turn slowly left.");
        assert_eq!(turn(Side::Right, false), "Turn slowly right.");
        assert_eq!(turn(Side::Left, true), "Turn around slowly, to your left.");
        assert_eq!(p.say(&Prompt::Stop), "Stop.");
        assert_eq!(
            p.say(&Prompt::GoStraight { distance_m: 5.73 }),
            "Go straight, about 6 metres."
        );
        assert_eq!(
            p.say(&Prompt::KeepGoing { distance_m: 4.2 }),
            "Keep going, about 4 metres."
        );
        assert_eq!(
            p.say(&Prompt::Arrived {
                place: r104.clone(),
                side: Some(Relative::Right),
                description: Some("The door opens inwards".into())
            }),
            "You have arrived at room 104. It is on your right. The door opens inwards."
        );
        assert_eq!(
            Phraser::new(Units::Metres, Verbosity::Expert).say(&Prompt::Arrived {
                place: r104.clone(),
                side: Some(Relative::Right),
                description: Some("The door opens inwards".into())
            }),
            "You have arrived at room 104. It is on your right."
        );
        assert_eq!(
            p.say(&Prompt::WhereAmI {
                place: place("Room 103"),
                direction: Relative::AheadLeft,
                distance_m: 2.2
            }),
            "You are near room 103. It is ahead on your left, about 2 metres."
        );
        assert_eq!(
            p.say(&Prompt::NoRoute {
                target: Target::Place(r104.clone())
            }),
            "I cannot find a way to room 104 from here."
        );
        assert_eq!(
            p.say(&Prompt::RouteSummary {
                place: r104.clone(),
                distance_m: 21.0
            }),
            "Room 104 is about 20 metres away."
        );
        assert_eq!(
            p.say(&Prompt::ConfirmNearest {
                category: Category::Restroom,
                place: place("Men's restroom"),
                distance_m: 24.0
            }),
            "The nearest restroom is the men's restroom, about 25 metres. Shall I take you there?"
        );
        assert_eq!(
            p.say(&Prompt::ConfirmNearest {
                category: Category::Restroom,
                place: place("Restroom"),
                distance_m: 24.0
            }),
            "The nearest restroom is about 25 metres away. Shall I take you there?"
        );
        assert_eq!(
            p.say(&Prompt::LookingForMarker),
            "Please stop, I am looking for a marker."
        );
        assert_eq!(p.say(&Prompt::NotUnderstood), "Sorry, I didn't catch that.");
    }

    #[test]
    fn pronunciation_and_proper_names() {
        let p = metres();
        let office = Place {
            id: "office-nguyen".into(),
            name: "Dr. Nguyen's office".into(),
            pronunciation: Some("Doctor Win's office".into()),
        };
        assert_eq!(
            p.say(&Prompt::Arrived {
                place: office.clone(),
                side: None,
                description: None
            }),
            "You have arrived at Doctor Win's office."
        );
        assert_eq!(
            p.say(&Prompt::Confirm { place: office }),
            "Doctor Win's office. Shall I take you there? Say yes or no."
        );
    }

    #[test]
    fn units_deserialise() {
        #[derive(Deserialize)]
        struct C {
            units: Units,
            verbosity: Verbosity,
        }
        let c: C = serde_json::from_str(r#"{"units":"feet","verbosity":"expert"}"#)
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(c.units, Units::Feet);
        assert_eq!(c.verbosity, Verbosity::Expert);
        let c: C = serde_json::from_str(
            r#"{"units":{"steps":{"step_length_m":0.7}},"verbosity":"novice"}"#,
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(c.units, Units::Steps { step_length_m: 0.7 });
    }

    #[test]
    fn calm_guidance_words() {
        let m = metres();
        assert_eq!(
            m.say(&Prompt::Bear {
                side: Side::Left,
                slight: false
            }),
            "Bear left."
        );
        assert_eq!(
            m.say(&Prompt::Bear {
                side: Side::Right,
                slight: true
            }),
            "Bear right a little."
        );
        let left90 = 88f64.to_radians();
        assert_eq!(
            m.say(&Prompt::TurnBy { angle_rad: left90 }),
            "Turn left, about 90 degrees."
        );
        assert_eq!(
            m.say(&Prompt::TurnBy {
                angle_rad: -48f64.to_radians()
            }),
            "Turn right, about 45 degrees."
        );
        // A third of a step above 45°: the larger step is said (people under-turn).
        assert_eq!(
            m.say(&Prompt::TurnBy {
                angle_rad: -50f64.to_radians()
            }),
            "Turn right, about 60 degrees."
        );
        assert_eq!(
            m.say(&Prompt::TurnAhead {
                distance_m: 3.2,
                angle_rad: left90
            }),
            "In 3 metres, turn left."
        );
        let clock = m.with_turns(TurnWords::Clock);
        assert_eq!(
            clock.say(&Prompt::TurnBy { angle_rad: left90 }),
            "Turn to your 9 o'clock."
        );
        assert_eq!(
            clock.say(&Prompt::TurnBy {
                angle_rad: -50f64.to_radians()
            }),
            "Turn to your 2 o'clock."
        );
        // What is said is what the dialog puts in the prompt: rounded to the step.
        assert!((TurnWords::Degrees.said_rad(left90) - 90f64.to_radians()).abs() < 1e-12);
        assert!((TurnWords::Clock.said_rad(-0.1) + 30f64.to_radians()).abs() < 1e-12);
        assert!((TurnWords::Degrees.said_rad(3.1) - 180f64.to_radians()).abs() < 1e-12);
        let said = |deg: f64| TurnWords::Degrees.said_rad(deg.to_radians()).to_degrees();
        assert!((said(-82.0) + 90.0).abs() < 1e-9, "{}", said(-82.0));
        assert!((said(77.0) - 75.0).abs() < 1e-9, "{}", said(77.0));
    }
}
