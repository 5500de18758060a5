//! Intent parsing: what the wearer asked for, from recognised text.
//!
//! A small, offline grammar. Case, punctuation and filler words ("um", "please",
//! "could you", "I'd like", articles) are ignored and spoken numbers become digits
//! (see [`crate::numbers`]), so "Um, could you take me to room one oh four please?"
//! is `GoTo { target: "room 104" }`. Anything outside the grammar is
//! [`Intent::Unknown`]; the dialog may still try such text as a bare place name.

use waymark_maps::destination::Category;

use crate::numbers;

/// What the wearer asked for.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Intent {
    /// "Take me to X", "go to X", "navigate to X", "I want to go to X", "where is X".
    GoTo {
        /// The normalised place text: lowercase, numbers as digits, no fillers.
        target: String,
    },
    /// "Nearest restroom", "take me to the nearest toilet", "where is a water fountain".
    Nearest {
        /// The kind of place asked for.
        category: Category,
    },
    /// "Where am I", "where are we".
    WhereAmI,
    /// "Repeat", "say that again", "what did you say".
    Repeat,
    /// "Cancel", "never mind": ends the route (or the question).
    Cancel,
    /// "Stop", "halt": during guidance the wearer stands still and guidance waits, as
    /// after "pause guidance", until "resume guidance" (or "cancel" ends the route);
    /// otherwise as [`Intent::Cancel`]. Stopping at once is the safe direction; ending
    /// the route is not needed for it, so a "stop" heard in chatter costs one "resume".
    Stop,
    /// "Yes", "yeah", "yes please", "correct".
    Yes,
    /// "No", "nope".
    No,
    /// "The first one", "the second", "the last one", "option two": picks from a list
    /// the dialog offered (zero-based).
    Choose {
        /// Zero-based index; [`usize::MAX`] means "the last one".
        index: usize,
    },
    /// "Help", "what can I say".
    Help,
    /// "How far", "how much further".
    HowFar,
    /// "What is next", "which way".
    WhatNext,
    /// "What is around me", "what is near me": the places within a few metres, each with
    /// its clock direction.
    AroundMe,
    /// "Speak faster" / "speak slower".
    SpeechRate {
        /// True for faster.
        faster: bool,
    },
    /// "Louder" / "quieter".
    Volume {
        /// True for louder.
        louder: bool,
    },
    /// "More detail" / "less detail": the verbosity of guidance.
    Detail {
        /// True for more.
        more: bool,
    },
    /// "Pause guidance": no movement prompts until "resume".
    Pause,
    /// "Resume guidance".
    Resume,
    /// Not in the grammar.
    Unknown,
}

/// How much a false accept of an intent would cost, which sets how sure the recogniser
/// must be before the dialog acts on it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Stakes {
    /// Acts at once on the walk (yes, no, a choice, cancel, stop, pause, resume): a false
    /// accept confirms, refuses or ends a walk. Needs the strictest evidence.
    Acting,
    /// Changes how waymark speaks (rate, volume, detail): easy to undo, but not harmless.
    Setting,
    /// A question: a false accept makes waymark say something.
    Question,
    /// A request to go somewhere: always confirmed before anything happens.
    Request,
}

impl Intent {
    /// The intent's name as `waymark listen --json` prints it.
    pub fn name(&self) -> &'static str {
        match self {
            Intent::GoTo { .. } => "navigate",
            Intent::Nearest { .. } => "nearest",
            Intent::WhereAmI => "where_am_i",
            Intent::Repeat => "repeat",
            Intent::Cancel => "cancel",
            Intent::Stop => "stop",
            Intent::Yes => "yes",
            Intent::No => "no",
            Intent::Choose { .. } => "choose",
            Intent::Help => "help",
            Intent::HowFar => "how_far",
            Intent::WhatNext => "what_next",
            Intent::AroundMe => "around_me",
            Intent::SpeechRate { faster: true } => "faster",
            Intent::SpeechRate { faster: false } => "slower",
            Intent::Volume { louder: true } => "louder",
            Intent::Volume { louder: false } => "quieter",
            Intent::Detail { more: true } => "more_detail",
            Intent::Detail { more: false } => "less_detail",
            Intent::Pause => "pause",
            Intent::Resume => "resume",
            Intent::Unknown => "unknown",
        }
    }

    /// True for the acting intents that only make the wearer stand still ("stop",
    /// "pause guidance"): a false accept of them costs a "resume", never a step.
    pub fn only_halts(&self) -> bool {
        matches!(self, Intent::Stop | Intent::Pause)
    }

    /// What a false accept of this intent would cost. [`Intent::Unknown`] counts as
    /// acting: nothing outside the grammar may slip through on lenient evidence.
    pub fn stakes(&self) -> Stakes {
        match self {
            Intent::GoTo { .. } | Intent::Nearest { .. } => Stakes::Request,
            Intent::WhereAmI
            | Intent::Repeat
            | Intent::Help
            | Intent::HowFar
            | Intent::WhatNext
            | Intent::AroundMe => Stakes::Question,
            Intent::SpeechRate { .. } | Intent::Volume { .. } | Intent::Detail { .. } => {
                Stakes::Setting
            }
            Intent::Yes
            | Intent::No
            | Intent::Choose { .. }
            | Intent::Cancel
            | Intent::Stop
            | Intent::Pause
            | Intent::Resume
            | Intent::Unknown => Stakes::Acting,
        }
    }
}

/// Filler words dropped anywhere.
const FILLERS: &[&str] = &[
    "um", "umm", "uh", "uhh", "uhm", "er", "erm", "hmm", "ah", "oh", "please", "the", "a", "an",
    "hey", "so", "just", "now", "well", "kindly", "sorry", "waymark", "thanks", "thank",
];

/// Multi-word fillers dropped anywhere (after contractions are expanded).
const FILLER_PHRASES: &[&[&str]] = &[
    &["thank", "you"],
    &["could", "you"],
    &["can", "you"],
    &["would", "you"],
    &["will", "you"],
    &["i", "would", "like"],
    &["i", "would", "love"],
    &["i", "want"],
    &["i", "wanna"],
    &["i", "need"],
    &["i", "have"],
];

/// Contractions expanded before anything else.
const CONTRACTIONS: &[(&str, &[&str])] = &[
    ("i'd", &["i", "would"]),
    ("i'm", &["i", "am"]),
    ("what's", &["what", "is"]),
    ("where's", &["where", "is"]),
    ("that's", &["that", "is"]),
    ("it's", &["it", "is"]),
    ("let's", &["let", "us"]),
    ("lets", &["let", "us"]),
    ("how's", &["how", "is"]),
    ("wanna", &["want", "to"]),
    ("gotta", &["have", "to"]),
];

/// Prefixes that introduce a destination; the rest of the text is the target.
const NAV_PREFIXES: &[&[&str]] = &[
    &["take", "me", "to"],
    &["bring", "me", "to"],
    &["guide", "me", "to"],
    &["lead", "me", "to"],
    &["get", "me", "to"],
    &["walk", "me", "to"],
    &["show", "me", "way", "to"],
    &["show", "me", "to"],
    &["navigate", "me", "to"],
    &["navigate", "to"],
    &["navigate"],
    &["go", "to"],
    &["head", "to"],
    &["let", "us", "go", "to"],
    &["directions", "to"],
    &["route", "to"],
    &["way", "to"],
    &["how", "do", "i", "get", "to"],
    &["how", "to", "get", "to"],
    &["where", "can", "i", "find"],
    &["where", "is"],
    &["where", "are"],
    &["is", "there"],
    &["am", "looking", "for"],
    &["looking", "for"],
    &["search", "for"],
    &["find", "me"],
    &["find"],
    &["take", "me"],
];

/// Whole utterances (after normalisation) and their intents.
const PHRASES: &[(&[&str], Intent)] = &[
    (&["where", "am", "i"], Intent::WhereAmI),
    (&["where", "am", "i", "now"], Intent::WhereAmI),
    (&["where", "are", "we"], Intent::WhereAmI),
    (&["where", "i", "am"], Intent::WhereAmI),
    (&["what", "is", "around", "me"], Intent::AroundMe),
    (&["what", "is", "around"], Intent::AroundMe),
    (&["what", "is", "near", "me"], Intent::AroundMe),
    (&["what", "is", "nearby"], Intent::AroundMe),
    (&["what", "is", "here"], Intent::AroundMe),
    (&["speak", "faster"], Intent::SpeechRate { faster: true }),
    (&["talk", "faster"], Intent::SpeechRate { faster: true }),
    (&["faster"], Intent::SpeechRate { faster: true }),
    (&["speak", "slower"], Intent::SpeechRate { faster: false }),
    (&["talk", "slower"], Intent::SpeechRate { faster: false }),
    (&["slower"], Intent::SpeechRate { faster: false }),
    (
        &["speak", "more", "slowly"],
        Intent::SpeechRate { faster: false },
    ),
    (&["louder"], Intent::Volume { louder: true }),
    (&["speak", "louder"], Intent::Volume { louder: true }),
    (&["speak", "up"], Intent::Volume { louder: true }),
    (&["volume", "up"], Intent::Volume { louder: true }),
    (&["quieter"], Intent::Volume { louder: false }),
    (&["speak", "quieter"], Intent::Volume { louder: false }),
    (
        &["speak", "more", "quietly"],
        Intent::Volume { louder: false },
    ),
    (&["volume", "down"], Intent::Volume { louder: false }),
    (&["more", "detail"], Intent::Detail { more: true }),
    (&["more", "details"], Intent::Detail { more: true }),
    (&["less", "detail"], Intent::Detail { more: false }),
    (&["fewer", "details"], Intent::Detail { more: false }),
    (&["less", "details"], Intent::Detail { more: false }),
    (&["pause"], Intent::Pause),
    (&["pause", "guidance"], Intent::Pause),
    (&["pause", "navigation"], Intent::Pause),
    (&["resume"], Intent::Resume),
    (&["resume", "guidance"], Intent::Resume),
    (&["resume", "navigation"], Intent::Resume),
    (&["continue", "guidance"], Intent::Resume),
    (&["my", "location"], Intent::WhereAmI),
    (&["location"], Intent::WhereAmI),
    (&["say", "that", "again"], Intent::Repeat),
    (&["say", "it", "again"], Intent::Repeat),
    (&["say", "again"], Intent::Repeat),
    (&["come", "again"], Intent::Repeat),
    (&["what", "did", "you", "say"], Intent::Repeat),
    (&["what", "was", "that"], Intent::Repeat),
    (&["one", "more", "time"], Intent::Repeat),
    (&["again"], Intent::Repeat),
    (&["pardon"], Intent::Repeat),
    (&["pardon", "me"], Intent::Repeat),
    (&["what"], Intent::Repeat),
    (&["huh"], Intent::Repeat),
    (&["never", "mind"], Intent::Cancel),
    (&["nevermind"], Intent::Cancel),
    (&["forget", "it"], Intent::Cancel),
    (&["help"], Intent::Help),
    (&["help", "me"], Intent::Help),
    (&["what", "can", "i", "say"], Intent::Help),
    (&["what", "can", "i", "do"], Intent::Help),
    (&["what", "do", "you", "do"], Intent::Help),
    (&["commands"], Intent::Help),
    (&["options"], Intent::Help),
    (&["what", "are", "my", "options"], Intent::Help),
    (&["how", "much", "further"], Intent::HowFar),
    (&["how", "much", "farther"], Intent::HowFar),
    (&["how", "much", "longer"], Intent::HowFar),
    (&["are", "we", "there", "yet"], Intent::HowFar),
    (&["distance"], Intent::HowFar),
    (&["what", "is", "next"], Intent::WhatNext),
    (&["what", "next"], Intent::WhatNext),
    (&["what", "now"], Intent::WhatNext),
    (&["next"], Intent::WhatNext),
    (&["next", "instruction"], Intent::WhatNext),
    (&["which", "way"], Intent::WhatNext),
    (&["which", "way", "now"], Intent::WhatNext),
    (&["what", "do", "i", "do"], Intent::WhatNext),
    (&["what", "should", "i", "do"], Intent::WhatNext),
    (&["that", "is", "right"], Intent::Yes),
    (&["that", "is", "correct"], Intent::Yes),
    (&["that", "is", "it"], Intent::Yes),
    (&["go", "ahead"], Intent::Yes),
    (&["sounds", "good"], Intent::Yes),
    (&["do", "it"], Intent::Yes),
    (&["take", "me", "there"], Intent::Yes),
    (&["go", "there"], Intent::Yes),
    (&["let", "us", "go"], Intent::Yes),
    (&["not", "that"], Intent::No),
    (&["not", "that", "1"], Intent::No),
    (&["not", "there"], Intent::No),
];

/// Words that, first in an utterance, mean yes.
const YES: &[&str] = &[
    "yes",
    "yeah",
    "yea",
    "yep",
    "yup",
    "ya",
    "yah",
    "sure",
    "correct",
    "right",
    "affirmative",
    "ok",
    "okay",
    "alright",
    "definitely",
    "absolutely",
    "exactly",
];

/// Words that, first in an utterance, mean no.
const NO: &[&str] = &["no", "nope", "nah", "negative", "wrong", "incorrect"];

/// Words that, first in an utterance, mean cancel, and words that may follow them.
const CANCEL: &[&str] = &["cancel", "quit", "abort"];
/// Words that, first in an utterance, mean stop (followed by any of `CANCEL_TAIL`).
const STOP: &[&str] = &["stop", "halt"];
const CANCEL_TAIL: &[&str] = &[
    "guidance",
    "guiding",
    "navigation",
    "navigating",
    "route",
    "trip",
    "that",
    "it",
    "everything",
    "all",
    "me",
];

/// Words that, first in an utterance, mean repeat, and words that may follow them.
const REPEAT: &[&str] = &["repeat"];
const REPEAT_TAIL: &[&str] = &[
    "that",
    "it",
    "again",
    "last",
    "instruction",
    "message",
    "yourself",
    "please",
];

/// Ordinal words for choosing from a list.
const ORDINALS: &[(&str, usize)] = &[
    ("first", 0),
    ("second", 1),
    ("third", 2),
    ("fourth", 3),
    ("fifth", 4),
    ("last", usize::MAX),
    ("latter", usize::MAX),
    ("former", 0),
];

/// Category words and phrases, longest first where they overlap.
const CATEGORY_WORDS: &[(&[&str], Category)] = &[
    (&["rest", "room"], Category::Restroom),
    (&["rest", "rooms"], Category::Restroom),
    (&["restroom"], Category::Restroom),
    (&["restrooms"], Category::Restroom),
    (&["toilet"], Category::Restroom),
    (&["toilets"], Category::Restroom),
    (&["bathroom"], Category::Restroom),
    (&["bathrooms"], Category::Restroom),
    (&["washroom"], Category::Restroom),
    (&["washrooms"], Category::Restroom),
    (&["lavatory"], Category::Restroom),
    (&["loo"], Category::Restroom),
    (&["wc"], Category::Restroom),
    (&["water", "fountain"], Category::WaterFountain),
    (&["water", "fountains"], Category::WaterFountain),
    (&["drinking", "fountain"], Category::WaterFountain),
    (&["drinking", "water"], Category::WaterFountain),
    (&["water", "cooler"], Category::WaterFountain),
    (&["fountain"], Category::WaterFountain),
    (&["water"], Category::WaterFountain),
    (&["emergency", "exit"], Category::Exit),
    (&["way", "out"], Category::Exit),
    (&["exit"], Category::Exit),
    (&["exits"], Category::Exit),
    (&["elevator"], Category::Elevator),
    (&["elevators"], Category::Elevator),
    (&["lift"], Category::Elevator),
    (&["lifts"], Category::Elevator),
    (&["stairs"], Category::Stairs),
    (&["stair"], Category::Stairs),
    (&["staircase"], Category::Stairs),
    (&["stairway"], Category::Stairs),
    (&["stairwell"], Category::Stairs),
    (&["fire", "extinguisher"], Category::FireExtinguisher),
    (&["fire", "extinguishers"], Category::FireExtinguisher),
    (&["extinguisher"], Category::FireExtinguisher),
];

/// Words meaning "nearest", which may come before a category.
const NEAREST: &[&str] = &[
    "nearest", "closest", "next", "near", "nearby", "any", "some",
];

/// Parses recognised text into an intent.
///
/// ```
/// use waymark_voice::intent::{parse, Intent};
/// assert_eq!(
///     parse("Take me to room one oh four, please."),
///     Intent::GoTo { target: "room 104".into() }
/// );
/// assert_eq!(parse("What did you say?"), Intent::Repeat);
/// ```
pub fn parse(text: &str) -> Intent {
    let words = words(text);
    let w: Vec<&str> = words.iter().map(String::as_str).collect();
    parse_words(&w)
}

/// The normalised words of an utterance as one string: lowercase, numbers as digits,
/// contractions expanded, fillers dropped. This is the text a bare place name is
/// matched with.
///
/// ```
/// use waymark_voice::intent::normalize;
/// assert_eq!(normalize("Um, the room one ten?"), "room 110");
/// ```
pub fn normalize(text: &str) -> String {
    words(text).join(" ")
}

/// Normalised words of an utterance.
fn words(text: &str) -> Vec<String> {
    let mut expanded: Vec<String> = Vec::new();
    for w in numbers::split_words(text) {
        match CONTRACTIONS.iter().find(|(c, _)| *c == w) {
            Some((_, parts)) => expanded.extend(parts.iter().map(|p| p.to_string())),
            None => expanded.push(w),
        }
    }
    let refs: Vec<&str> = expanded.iter().map(String::as_str).collect();
    let digits = numbers::words_to_digits(&refs);
    // Drop multi-word fillers, then single ones.
    let mut out: Vec<String> = Vec::new();
    let mut i = 0;
    while i < digits.len() {
        let rest: Vec<&str> = digits[i..].iter().map(String::as_str).collect();
        if let Some(p) = FILLER_PHRASES.iter().find(|p| rest.starts_with(p)) {
            i += p.len();
            continue;
        }
        if !FILLERS.contains(&digits[i].as_str()) {
            out.push(digits[i].clone());
        }
        i += 1;
    }
    out
}

fn parse_words(w: &[&str]) -> Intent {
    // "I want to go to …" leaves a leading "to" after the fillers are dropped.
    let w = match w {
        ["to", rest @ ..] if !rest.is_empty() => rest,
        _ => w,
    };
    if w.is_empty() {
        return Intent::Unknown;
    }
    if let Some((_, intent)) = PHRASES.iter().find(|(p, _)| *p == w) {
        return intent.clone();
    }
    let first = w[0];
    let rest = &w[1..];
    if YES.contains(&first) {
        return Intent::Yes;
    }
    if NO.contains(&first) {
        // "No, take me to room 105" is a new request, not only a refusal.
        return match parse_words(rest) {
            i @ (Intent::GoTo { .. } | Intent::Nearest { .. }) => i,
            _ => Intent::No,
        };
    }
    if CANCEL.contains(&first) && rest.iter().all(|r| CANCEL_TAIL.contains(r)) {
        return Intent::Cancel;
    }
    if STOP.contains(&first) && rest.iter().all(|r| CANCEL_TAIL.contains(r)) {
        return Intent::Stop;
    }
    if REPEAT.contains(&first) && rest.iter().all(|r| REPEAT_TAIL.contains(r)) {
        return Intent::Repeat;
    }
    if let Some(index) = choice(w) {
        return Intent::Choose { index };
    }
    if w.starts_with(&["how", "far"]) {
        return Intent::HowFar;
    }
    if let Some(p) = NAV_PREFIXES.iter().find(|p| w.starts_with(p)) {
        let target = &w[p.len()..];
        if let Some(category) = category_phrase(target) {
            return Intent::Nearest { category };
        }
        let target = match target {
            [n, t @ ..] if NEAREST.contains(n) && !t.is_empty() => t,
            t => t,
        };
        if target.is_empty() {
            return Intent::Unknown;
        }
        return Intent::GoTo {
            target: target.join(" "),
        };
    }
    if let Some(category) = category_phrase(w) {
        return Intent::Nearest { category };
    }
    Intent::Unknown
}

/// "first", "the second one", "last one", "option 2", "number 2 please".
fn choice(w: &[&str]) -> Option<usize> {
    let tail_ok = |t: &[&str]| {
        t.iter()
            .all(|x| matches!(*x, "1" | "ones" | "option" | "choice" | "place" | "please"))
    };
    if let Some((_, index)) = ORDINALS.iter().find(|(o, _)| *o == w[0])
        && tail_ok(&w[1..])
    {
        return Some(*index);
    }
    if let ["option" | "choice", n] = w {
        let n: usize = n.parse().ok()?;
        return n.checked_sub(1);
    }
    None
}

/// A category phrase, optionally after "nearest": "nearest restroom", "water fountain".
pub fn category_phrase(w: &[&str]) -> Option<Category> {
    let w = match w {
        [n, rest @ ..] if NEAREST.contains(n) && !rest.is_empty() => rest,
        _ => w,
    };
    // Allow a trailing "one"/"here"/"please" ("nearest toilet here").
    let w = match w {
        [rest @ .., "1" | "here" | "around" | "nearby" | "please"] if !rest.is_empty() => rest,
        _ => w,
    };
    CATEGORY_WORDS
        .iter()
        .find(|(p, _)| *p == w)
        .map(|(_, c)| *c)
}

/// The words a category is spoken with ("restroom", "water fountain").
pub fn category_words(category: Category) -> &'static str {
    match category {
        Category::Room => "room",
        Category::Restroom => "restroom",
        Category::WaterFountain => "water fountain",
        Category::Exit => "exit",
        Category::Elevator => "elevator",
        Category::Stairs => "stairs",
        Category::FireExtinguisher => "fire extinguisher",
        Category::Office => "office",
        Category::Other => "place",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn goto(t: &str) -> Intent {
        Intent::GoTo { target: t.into() }
    }

    #[test]
    fn navigation_requests() {
        for said in [
            "take me to room 104",
            "Take me to room one oh four.",
            "go to room one hundred and four",
            "navigate to room one hundred four",
            "I want to go to room one zero four",
            "I'd like to go to room a hundred and four, please",
            "Um, could you take me to the room 104?",
            "uh navigate to room 104",
            "where is room 104",
            "bring me to room 104",
        ] {
            assert_eq!(parse(said), goto("room 104"), "{said}");
        }
        assert_eq!(parse("go to the main exit"), goto("main exit"));
        assert_eq!(parse("take me to room ten"), goto("room 10"));
        assert_eq!(parse("take me to room one ten"), goto("room 110"));
    }

    #[test]
    fn nearest_category_with_synonyms() {
        let n = |category| Intent::Nearest { category };
        assert_eq!(parse("nearest restroom"), n(Category::Restroom));
        assert_eq!(
            parse("Take me to the nearest restroom"),
            n(Category::Restroom)
        );
        assert_eq!(
            parse("Where is the nearest water fountain?"),
            n(Category::WaterFountain)
        );
        assert_eq!(parse("closest toilet please"), n(Category::Restroom));
        assert_eq!(parse("I need a bathroom"), n(Category::Restroom));
        assert_eq!(parse("washroom"), n(Category::Restroom));
        assert_eq!(
            parse("where can I find drinking water"),
            n(Category::WaterFountain)
        );
        assert_eq!(parse("fountain"), n(Category::WaterFountain));
        assert_eq!(parse("take me to the way out"), n(Category::Exit));
        assert_eq!(parse("nearest exit"), n(Category::Exit));
        assert_eq!(parse("go to the lift"), n(Category::Elevator));
        assert_eq!(parse("nearest elevator"), n(Category::Elevator));
        assert_eq!(parse("where are the stairs"), n(Category::Stairs));
        assert_eq!(
            parse("where is the nearest fire extinguisher"),
            n(Category::FireExtinguisher)
        );
    }

    #[test]
    fn commands() {
        assert_eq!(parse("Where am I?"), Intent::WhereAmI);
        assert_eq!(parse("where are we"), Intent::WhereAmI);
        assert_eq!(parse("repeat"), Intent::Repeat);
        assert_eq!(parse("Repeat that please"), Intent::Repeat);
        assert_eq!(parse("say that again"), Intent::Repeat);
        assert_eq!(parse("What did you say?"), Intent::Repeat);
        assert_eq!(parse("cancel"), Intent::Cancel);
        assert_eq!(parse("Stop!"), Intent::Stop);
        assert_eq!(parse("stop guidance"), Intent::Stop);
        assert_eq!(parse("cancel the route"), Intent::Cancel);
        assert_eq!(parse("stop navigation"), Intent::Stop);
        assert_eq!(parse("quit navigation"), Intent::Cancel);
        assert_eq!(parse("never mind"), Intent::Cancel);
        assert_eq!(parse("help"), Intent::Help);
        assert_eq!(parse("what can I say"), Intent::Help);
        assert_eq!(parse("how far"), Intent::HowFar);
        assert_eq!(parse("how far is it"), Intent::HowFar);
        assert_eq!(parse("what's next"), Intent::WhatNext);
    }

    #[test]
    fn yes_no_and_choices() {
        for y in [
            "yes",
            "Yeah.",
            "yes please",
            "correct",
            "yep",
            "okay",
            "that's right",
        ] {
            assert_eq!(parse(y), Intent::Yes, "{y}");
        }
        for n in ["no", "Nope", "no thanks", "no thank you"] {
            assert_eq!(parse(n), Intent::No, "{n}");
        }
        assert_eq!(parse("no, take me to room 105"), goto("room 105"));
        assert_eq!(parse("the first one"), Intent::Choose { index: 0 });
        assert_eq!(parse("the second one"), Intent::Choose { index: 1 });
        assert_eq!(parse("second"), Intent::Choose { index: 1 });
        assert_eq!(parse("the last one"), Intent::Choose { index: usize::MAX });
        assert_eq!(parse("option two"), Intent::Choose { index: 1 });
    }

    #[test]
    fn out_of_grammar_is_unknown() {
        assert_eq!(parse(""), Intent::Unknown);
        assert_eq!(parse("um"), Intent::Unknown);
        assert_eq!(parse("what a lovely day"), Intent::Unknown);
        assert_eq!(parse("take me to"), Intent::Unknown);
        assert_eq!(parse("room 104"), Intent::Unknown);
        assert_eq!(normalize("the room one oh four, please"), "room 104");
    }
}
