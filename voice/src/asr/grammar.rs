//! What the recognizers may hear: the sentences the dialog understands, in spoken words.
//!
//! A [`Grammar`] is a few *parts*, each a set of prefixes followed by a set of bodies
//! ("take me to" | "go to" … × "room one oh four" | "the west restroom" …). The same parts
//! give a JSGF grammar for PocketSphinx ([`Grammar::jsgf`]) and the expanded phrase list
//! for Vosk ([`Grammar::phrases`]), so both backends accept exactly the same sentences.
//! [`Grammar::for_dialog`] builds it from the map's destinations; every sentence it
//! contains parses back through [`crate::intent::parse`] to the intent it was made for
//! ([`Grammar::sentences`]), and places whose spoken forms would not are left out with a
//! warning. [`Grammar::for_sentences`] is a plain list (prompts, tests).

use std::collections::BTreeSet;

use waymark_maps::destination::{Category, Destination};

use crate::asr::AsrError;
use crate::intent::{self, Intent};
use crate::numbers;

/// Prefixes of a request to go somewhere.
const NAVIGATE: &[&str] = &["take me to", "go to", "navigate to", "where is"];

/// Prefixes of a request for the nearest place of a kind.
const NEAREST: &[&str] = &[
    "take me to the nearest",
    "go to the nearest",
    "where is the nearest",
    "nearest",
];

/// Categories that "the nearest …" can ask for.
const NEAREST_CATEGORIES: &[Category] = &[
    Category::Restroom,
    Category::WaterFountain,
    Category::Exit,
    Category::Elevator,
    Category::Stairs,
    Category::FireExtinguisher,
];

/// Answers, commands and choices: whole utterances and what they mean.
fn fixed_sentences() -> Vec<(&'static str, Intent)> {
    use Intent::*;
    vec![
        ("yes", Yes),
        ("yeah", Yes),
        ("yes please", Yes),
        ("correct", Yes),
        ("no", No),
        ("nope", No),
        ("no thanks", No),
        ("cancel", Cancel),
        ("stop", Stop),
        ("never mind", Cancel),
        ("where am i", WhereAmI),
        ("repeat", Repeat),
        ("repeat that", Repeat),
        ("say that again", Repeat),
        ("help", Help),
        ("what can i say", Help),
        ("what is next", WhatNext),
        ("how far", HowFar),
        ("how much further", HowFar),
        ("the first one", Choose { index: 0 }),
        ("the second one", Choose { index: 1 }),
        ("the third one", Choose { index: 2 }),
        ("the fourth one", Choose { index: 3 }),
        ("the last one", Choose { index: usize::MAX }),
        ("option one", Choose { index: 0 }),
        ("option two", Choose { index: 1 }),
        ("option three", Choose { index: 2 }),
        ("what is around me", AroundMe),
        ("speak faster", SpeechRate { faster: true }),
        ("speak slower", SpeechRate { faster: false }),
        ("louder", Volume { louder: true }),
        ("quieter", Volume { louder: false }),
        ("more detail", Detail { more: true }),
        ("less detail", Detail { more: false }),
        ("pause guidance", Pause),
        ("resume guidance", Resume),
    ]
}

/// One sentence of a grammar and the intent it was made for.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Sentence {
    /// The words, lowercase, separated by single spaces.
    pub text: String,
    /// What [`crate::intent::parse`] makes of it; `None` in [`Grammar::for_sentences`].
    pub intent: Option<Intent>,
}

/// Prefixes × bodies; a body carries its intent given the prefix.
#[derive(Clone, Debug)]
struct Part {
    /// Rule name in the JSGF.
    name: &'static str,
    /// Alternatives spoken first ("" for none).
    prefixes: Vec<String>,
    /// Alternatives spoken after a prefix, with the intent of the whole sentence.
    bodies: Vec<(String, Option<Intent>)>,
}

/// The sentences a recognizer is restricted to.
#[derive(Clone, Debug)]
pub struct Grammar {
    parts: Vec<Part>,
}

/// Words as the grammar keeps them: [`numbers::speakable`] (lowercase, numbers in
/// words, punctuation dropped) and only letters and apostrophes.
fn clean(text: &str) -> String {
    numbers::speakable(text)
        .split_whitespace()
        .filter(|w| w.chars().all(|c| c.is_alphabetic() || c == '\''))
        .collect::<Vec<_>>()
        .join(" ")
}

fn join(prefix: &str, body: &str) -> String {
    match (prefix.is_empty(), body.is_empty()) {
        (true, _) => body.to_owned(),
        (_, true) => prefix.to_owned(),
        _ => format!("{prefix} {body}"),
    }
}

/// Every spoken form of a place name: each number in it in every room-number spelling
/// ("Room 104" → "room one oh four", "room one zero four", …). The pronunciation check
/// ([`super::lexicon`]) checks exactly these words.
pub(crate) fn spoken_forms(display: &str) -> Vec<String> {
    // Split at the first run of digits; recurse on the rest.
    let Some(start) = display.find(|c: char| c.is_ascii_digit()) else {
        return vec![clean(display)];
    };
    let digits_len = display[start..]
        .find(|c: char| !c.is_ascii_digit())
        .unwrap_or(display.len() - start);
    let (head, digits, tail) = (
        &display[..start],
        &display[start..start + digits_len],
        &display[start + digits_len..],
    );
    let head = clean(head);
    let mut out = Vec::new();
    for number in numbers::room_number_spellings(digits) {
        for rest in spoken_forms(tail) {
            out.push(join(&join(&head, &number), &rest));
        }
    }
    out
}

/// The intent "take me to `place`" should have: the nearest of a category when the
/// place words are a category phrase ("restroom"), else going to the normalised place.
fn place_intent(place: &str) -> Intent {
    let normal = intent::normalize(place);
    let words: Vec<&str> = normal.split_whitespace().collect();
    match intent::category_phrase(&words) {
        Some(category) => Intent::Nearest { category },
        None => Intent::GoTo { target: normal },
    }
}

impl Grammar {
    /// The grammar of the dialog for a map's destinations: going to each destination by
    /// its name, aliases and pronunciation ("take me to room one oh four", "where is the
    /// water fountain"), the nearest place of a kind, yes and no, the commands (cancel,
    /// stop, where am i, repeat, say that again, help, what is next, how far) and
    /// choices ("the first one").
    pub fn for_dialog(destinations: &[Destination]) -> Grammar {
        let mut places: BTreeSet<String> = BTreeSet::new();
        for d in destinations {
            let mut names = vec![d.name.clone()];
            names.extend(d.aliases.iter().cloned());
            names.extend(d.pronunciation.iter().cloned());
            for name in names {
                for form in spoken_forms(&name) {
                    if form.is_empty() {
                        continue;
                    }
                    let room_like = d.category == Category::Room
                        || form.split_whitespace().any(|w| numbers::normalize(w) != w);
                    if !room_like && !form.starts_with("the ") {
                        places.insert(format!("the {form}"));
                    }
                    places.insert(form);
                }
            }
        }
        let prefixes = |list: &[&str]| list.iter().map(|p| (*p).to_owned()).collect::<Vec<_>>();
        let mut bodies = Vec::new();
        for place in places {
            let want = place_intent(&place);
            let ok = NAVIGATE
                .iter()
                .all(|p| intent::parse(&join(p, &place)) == want);
            if ok {
                bodies.push((place, Some(want)));
            } else {
                tracing::warn!(place, "left out of the grammar: it does not parse back");
            }
        }
        let mut parts = vec![Part {
            name: "navigate",
            prefixes: prefixes(NAVIGATE),
            bodies,
        }];
        let categories: BTreeSet<Category> = destinations
            .iter()
            .map(|d| d.category)
            .filter(|c| NEAREST_CATEGORIES.contains(c))
            .collect();
        if !categories.is_empty() {
            parts.push(Part {
                name: "nearest",
                prefixes: prefixes(NEAREST),
                bodies: categories
                    .into_iter()
                    .map(|c| {
                        (
                            intent::category_words(c).to_owned(),
                            Some(Intent::Nearest { category: c }),
                        )
                    })
                    .collect(),
            });
        }
        parts.push(Part {
            name: "fixed",
            prefixes: vec![String::new()],
            bodies: fixed_sentences()
                .into_iter()
                .map(|(s, i)| (s.to_owned(), Some(i)))
                .collect(),
        });
        Grammar { parts }
    }

    /// A grammar of exactly these sentences, rewritten with [`numbers::speakable`]
    /// (prompts as a recognizer hears them back). Empty sentences are dropped.
    pub fn for_sentences(sentences: &[String]) -> Grammar {
        let mut seen = BTreeSet::new();
        let bodies = sentences
            .iter()
            .map(|s| clean(s))
            .filter(|s| !s.is_empty() && seen.insert(s.clone()))
            .map(|s| (s, None))
            .collect();
        Grammar {
            parts: vec![Part {
                name: "sentence",
                prefixes: vec![String::new()],
                bodies,
            }],
        }
    }

    /// Every sentence with the intent it was made for, in grammar order.
    pub fn sentences(&self) -> Vec<Sentence> {
        let mut out = Vec::new();
        for part in &self.parts {
            for prefix in &part.prefixes {
                for (body, intent) in &part.bodies {
                    out.push(Sentence {
                        text: join(prefix, body),
                        intent: intent.clone(),
                    });
                }
            }
        }
        out
    }

    /// Every sentence, for a phrase-list recognizer (Vosk).
    pub fn phrases(&self) -> Vec<String> {
        self.sentences().into_iter().map(|s| s.text).collect()
    }

    /// Every word the grammar uses, sorted.
    pub fn words(&self) -> BTreeSet<String> {
        self.phrases()
            .iter()
            .flat_map(|p| p.split_whitespace().map(str::to_owned).collect::<Vec<_>>())
            .collect()
    }

    /// True when the grammar has no sentence.
    pub fn is_empty(&self) -> bool {
        self.parts
            .iter()
            .all(|p| p.bodies.is_empty() || p.prefixes.is_empty())
    }

    /// Checks every word with `known` (a pronunciation dictionary lookup); the error
    /// names the missing words.
    pub fn check_words(&self, mut known: impl FnMut(&str) -> bool) -> Result<(), AsrError> {
        let missing: Vec<String> = self.words().into_iter().filter(|w| !known(w)).collect();
        if missing.is_empty() {
            Ok(())
        } else {
            Err(AsrError::Grammar(format!(
                "words missing from the pronunciation dictionary (add them to the \
                 dictionary or give the destination a `pronunciation`): {}",
                missing.join(", ")
            )))
        }
    }

    /// The grammar in JSGF 1.0 (PocketSphinx), public rule `<utterance>`.
    pub fn jsgf(&self) -> String {
        let alternatives = |list: Vec<&str>| list.join(" | ");
        let mut rules = Vec::new();
        let mut public = Vec::new();
        for part in &self.parts {
            if part.bodies.is_empty() || part.prefixes.is_empty() {
                continue;
            }
            let bodies = alternatives(part.bodies.iter().map(|(b, _)| b.as_str()).collect());
            let spoken: Vec<&str> = part
                .prefixes
                .iter()
                .map(String::as_str)
                .filter(|p| !p.is_empty())
                .collect();
            let optional = part.prefixes.iter().any(String::is_empty);
            let rule = match (spoken.is_empty(), optional) {
                (true, _) => format!("<{}> = {bodies};", part.name),
                (false, false) => format!(
                    "<{0}> = ({1}) <{0}_body>;\n<{0}_body> = {bodies};",
                    part.name,
                    alternatives(spoken)
                ),
                (false, true) => format!(
                    "<{0}> = [{1}] <{0}_body>;\n<{0}_body> = {bodies};",
                    part.name,
                    alternatives(spoken)
                ),
            };
            rules.push(rule);
            public.push(format!("<{}>", part.name));
        }
        format!(
            "#JSGF V1.0;\ngrammar waymark;\npublic <utterance> = {};\n{}\n",
            if public.is_empty() {
                "<NULL>".to_owned()
            } else {
                public.join(" | ")
            },
            rules.join("\n")
        )
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Point2;

    use super::*;

    fn dest(id: &str, name: &str, aliases: &[&str], category: Category) -> Destination {
        Destination::named(id, name, aliases, category, Point2::new(0.0, 0.0))
    }

    fn sample() -> Vec<Destination> {
        vec![
            dest("room-104", "Room 104", &[], Category::Room),
            dest("room-110", "Room 110", &[], Category::Room),
            dest(
                "restroom-west",
                "West restroom",
                &["restroom", "toilet"],
                Category::Restroom,
            ),
            dest(
                "water-fountain",
                "Water fountain",
                &["fountain", "drinking fountain", "water"],
                Category::WaterFountain,
            ),
            dest(
                "exit",
                "Exit",
                &["main entrance", "way out"],
                Category::Exit,
            ),
        ]
    }

    #[test]
    fn every_sentence_parses_back_to_its_intent() {
        let g = Grammar::for_dialog(&sample());
        let sentences = g.sentences();
        assert!(sentences.len() > 100, "{}", sentences.len());
        for s in &sentences {
            let want = s.intent.clone();
            assert_eq!(Some(intent::parse(&s.text)), want, "{}", s.text);
        }
        let texts: BTreeSet<String> = g.phrases().into_iter().collect();
        for t in [
            "take me to room one oh four",
            "take me to room one zero four",
            "go to room one hundred four",
            "where is room one hundred and four",
            "take me to room one ten",
            "go to the restroom",
            "take me to the nearest restroom",
            "where is the water fountain",
            "yes",
            "no",
            "cancel",
            "stop",
            "where am i",
            "repeat",
            "say that again",
            "help",
            "what is next",
            "how far",
            "the first one",
        ] {
            assert!(texts.contains(t), "{t}");
        }
        assert_eq!(
            intent::parse("take me to room one hundred and four"),
            Intent::GoTo {
                target: intent::normalize("Room 104")
            }
        );
    }

    #[test]
    fn jsgf_has_every_part() {
        let g = Grammar::for_dialog(&sample());
        let j = g.jsgf();
        assert!(j.starts_with("#JSGF V1.0;"));
        assert!(j.contains("public <utterance> = <navigate> | <nearest> | <fixed>;"));
        assert!(j.contains("(take me to | go to | navigate to | where is) <navigate_body>"));
        assert!(j.contains("room one oh four"));
        assert!(
            !j.lines()
                .skip(1)
                .any(|l| l.contains(|c: char| c.is_ascii_digit()))
        );
    }

    #[test]
    fn sentences_and_missing_words() {
        let g = Grammar::for_sentences(&[
            "Did you mean Room 101?".to_owned(),
            "did you mean room 101".to_owned(),
            "".to_owned(),
        ]);
        assert_eq!(g.phrases(), ["did you mean room one oh one"]);
        assert_eq!(g.sentences()[0].intent, None);
        assert!(
            g.jsgf()
                .contains("<sentence> = did you mean room one oh one;")
        );
        let err = g.check_words(|w| w != "mean" && w != "did").unwrap_err();
        assert!(err.to_string().contains("did, mean"), "{err}");
        assert!(g.check_words(|_| true).is_ok());
        assert!(Grammar::for_sentences(&[]).is_empty());
    }
}
