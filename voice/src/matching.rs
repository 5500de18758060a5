//! Destination matching: which place the wearer meant.
//!
//! Names, aliases and pronunciations are normalised once (lowercase, spoken numbers as
//! digits, articles and the word "number" dropped). A query is scored against each of
//! them, and a destination takes its best score:
//!
//! | relation | score |
//! |---|---|
//! | same words | 1.0 |
//! | same letters, other spacing ("rest room" / "restroom") | 0.98 |
//! | weighted token overlap, fuzzy words (Jaro–Winkler, Levenshtein, Double Metaphone) | ≤ 0.95 |
//! | fuzzy whole string | ≤ 0.85 |
//!
//! **Numbers are compared as numbers, never as strings**: "room 104" and "room 105" are
//! one edit apart but different places, so a query whose number differs from a name's
//! number scores 0 against it. A number that is only part of another ("room 10" and
//! "room 110", as when "one" is lost from "one ten") scores low and can make the result
//! [`MatchResult::Ambiguous`], never [`MatchResult::One`]. Suggestions for unknown
//! places rank numbers by how close they are ("room 104" suggests 103 and 105).

use rphonetic::DoubleMetaphone;
use waymark_maps::destination::Destination;

use crate::numbers;

/// How a query matched the known destinations.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum MatchResult {
    /// One clear match: its destination id.
    One(String),
    /// Two or more close matches, best first: ask which.
    Ambiguous(Vec<String>),
    /// No match. `suggestions`: ids of places with similar names, best first (may be empty).
    None {
        /// Ids of the closest names, best first.
        suggestions: Vec<String>,
    },
}

/// A destination id with its match score in `[0, 1]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Scored {
    /// Destination id.
    pub id: String,
    /// Match score: 1 is an exact match.
    pub score: f64,
    /// True when the score comes from a partial number ("10" in "110"): never a clear match.
    pub partial_number: bool,
}

/// Score at or above which a single best match is taken as the one meant.
pub const ONE_MIN: f64 = 0.6;
/// The best match must lead the runner-up by this much to be the one meant.
pub const ONE_MARGIN: f64 = 0.1;
/// Matches within this of the best (and at least [`AMBIGUOUS_MIN`]) are offered as choices.
pub const AMBIGUOUS_MARGIN: f64 = 0.15;
/// Lowest score offered as a choice.
pub const AMBIGUOUS_MIN: f64 = 0.4;
/// At most this many choices are offered ("Did you mean A, B or C?").
pub const MAX_CHOICES: usize = 3;
/// At most this many suggestions are offered for an unknown place.
pub const MAX_SUGGESTIONS: usize = 2;
/// Lowest suggestion similarity offered.
const SUGGESTION_MIN: f64 = 0.5;
/// Word similarity below this counts as no match of the two words.
const WORD_MIN: f64 = 0.75;

/// One normalised name of a destination.
#[derive(Clone, Debug)]
struct Name {
    tokens: Vec<String>,
    joined: String,
    /// Metaphone codes (primary, alternate) of each token; empty for numbers.
    codes: Vec<(String, String)>,
}

impl Name {
    fn new(text: &str, dm: &DoubleMetaphone) -> Self {
        let tokens = normalize_tokens(text);
        let codes = tokens
            .iter()
            .map(|t| {
                if has_digit(t) {
                    (String::new(), String::new())
                } else {
                    let r = dm.double_metaphone(t);
                    (r.primary(), r.alternate())
                }
            })
            .collect();
        Self {
            joined: tokens.join(" "),
            tokens,
            codes,
        }
    }

    fn numbers(&self) -> Vec<&str> {
        self.tokens
            .iter()
            .filter(|t| has_digit(t))
            .map(String::as_str)
            .collect()
    }
}

#[derive(Clone, Debug)]
struct Entry {
    id: String,
    names: Vec<Name>,
}

/// Matches spoken place names against a list of destinations.
#[derive(Clone, Debug)]
pub struct Matcher {
    entries: Vec<Entry>,
    dm: DoubleMetaphone,
}

/// Normalised tokens of a name or query: lowercase, numbers as digits, articles and
/// "number" dropped.
pub fn normalize_tokens(text: &str) -> Vec<String> {
    numbers::normalize(text)
        .split_whitespace()
        .filter(|w| !matches!(*w, "the" | "a" | "an" | "number" | "no"))
        .map(str::to_string)
        .collect()
}

fn has_digit(s: &str) -> bool {
    s.chars().any(|c| c.is_ascii_digit())
}

fn is_number(s: &str) -> bool {
    !s.is_empty() && s.chars().all(|c| c.is_ascii_digit())
}

/// Numbers compare by value: "0104" is 104.
fn same_number(a: &str, b: &str) -> bool {
    if is_number(a) && is_number(b) {
        a.trim_start_matches('0') == b.trim_start_matches('0')
    } else {
        a == b
    }
}

/// Weight of a token in overlap scores: numbers say most, generic words least.
fn weight(t: &str) -> f64 {
    if has_digit(t) {
        2.0
    } else if matches!(t, "room" | "rooms") {
        0.5
    } else {
        1.0
    }
}

/// How a query's numbers relate to a name's numbers.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Numbers {
    /// Neither has numbers, or only the name has.
    NoneAsked,
    /// Every number of the query is a number of the name and vice versa.
    Same,
    /// A number of the query is the end (score 0.55) or start (0.45) of the name's.
    Partial(f64),
    /// The query has a number and the name has none.
    Missing,
    /// Different numbers.
    Different,
}

fn relate_numbers(q: &[&str], n: &[&str]) -> Numbers {
    if q.is_empty() {
        return Numbers::NoneAsked;
    }
    if n.is_empty() {
        return Numbers::Missing;
    }
    let all_in = |a: &[&str], b: &[&str]| a.iter().all(|x| b.iter().any(|y| same_number(x, y)));
    if all_in(q, n) && all_in(n, q) {
        return Numbers::Same;
    }
    if q.len() == 1 && n.len() == 1 {
        let (qn, nn) = (q[0].trim_start_matches('0'), n[0]);
        if !qn.is_empty() && nn.len() > qn.len() {
            if nn.ends_with(qn) {
                return Numbers::Partial(0.55);
            }
            if nn.starts_with(qn) {
                return Numbers::Partial(0.45);
            }
        }
    }
    Numbers::Different
}

impl Matcher {
    /// Indexes the names, aliases and pronunciations of `destinations`.
    pub fn new(destinations: &[Destination]) -> Self {
        let dm = DoubleMetaphone::default();
        let entries = destinations
            .iter()
            .map(|d| {
                let mut names = vec![Name::new(&d.name, &dm)];
                names.extend(d.aliases.iter().map(|a| Name::new(a, &dm)));
                names.extend(d.pronunciation.iter().map(|p| Name::new(p, &dm)));
                names.retain(|n| !n.tokens.is_empty());
                Entry {
                    id: d.id.clone(),
                    names,
                }
            })
            .collect();
        Self { entries, dm }
    }

    /// Matches a query against every destination.
    pub fn match_target(&self, query: &str) -> MatchResult {
        self.decide(query, |_| true)
    }

    /// Matches a query only against the destinations with the given ids (the answer to
    /// "Did you mean A or B?").
    pub fn match_among(&self, query: &str, ids: &[String]) -> MatchResult {
        self.decide(query, |id| ids.iter().any(|i| i == id))
    }

    /// Every destination with its score, best first (ties by id).
    pub fn rank(&self, query: &str) -> Vec<Scored> {
        self.rank_filtered(query, |_| true)
    }

    fn rank_filtered(&self, query: &str, keep: impl Fn(&str) -> bool) -> Vec<Scored> {
        let q = Name::new(query, &self.dm);
        let mut out: Vec<Scored> = self
            .entries
            .iter()
            .filter(|e| keep(&e.id))
            .map(|e| {
                let (score, partial_number) = e
                    .names
                    .iter()
                    .map(|n| self.score(&q, n))
                    .fold((0.0, false), |best, s| if s.0 > best.0 { s } else { best });
                Scored {
                    id: e.id.clone(),
                    score,
                    partial_number,
                }
            })
            .collect();
        out.sort_by(|a, b| b.score.total_cmp(&a.score).then_with(|| a.id.cmp(&b.id)));
        out
    }

    fn decide(&self, query: &str, keep: impl Fn(&str) -> bool + Copy) -> MatchResult {
        let ranked = self.rank_filtered(query, keep);
        let Some(top) = ranked.first() else {
            return MatchResult::None {
                suggestions: Vec::new(),
            };
        };
        let second = ranked.get(1).map_or(0.0, |s| s.score);
        if top.score >= ONE_MIN && !top.partial_number && top.score - second >= ONE_MARGIN {
            return MatchResult::One(top.id.clone());
        }
        let floor = AMBIGUOUS_MIN.max(top.score - AMBIGUOUS_MARGIN) - 1e-9;
        let close: Vec<String> = ranked
            .iter()
            .filter(|s| s.score >= floor && s.score > 0.0)
            .take(MAX_CHOICES)
            .map(|s| s.id.clone())
            .collect();
        if close.len() >= 2 {
            return MatchResult::Ambiguous(close);
        }
        MatchResult::None {
            suggestions: self.suggestions_filtered(query, keep),
        }
    }

    /// Ids of the places with names most similar to `query`, best first, for "Places
    /// with similar names: …". Numbers count by closeness here: "room 104" suggests
    /// rooms 103 and 105.
    pub fn suggestions(&self, query: &str) -> Vec<String> {
        self.suggestions_filtered(query, |_| true)
    }

    fn suggestions_filtered(&self, query: &str, keep: impl Fn(&str) -> bool) -> Vec<String> {
        let q = Name::new(query, &self.dm);
        if q.tokens.is_empty() {
            return Vec::new();
        }
        let mut scored: Vec<(f64, f64, &str)> = self
            .entries
            .iter()
            .filter(|e| keep(&e.id))
            .map(|e| {
                e.names.iter().map(|n| self.suggestion_score(&q, n)).fold(
                    (0.0, f64::INFINITY, e.id.as_str()),
                    |best, (s, d)| {
                        if s > best.0 || (s == best.0 && d < best.1) {
                            (s, d, best.2)
                        } else {
                            best
                        }
                    },
                )
            })
            .filter(|(s, _, _)| *s >= SUGGESTION_MIN)
            .collect();
        scored.sort_by(|a, b| {
            b.0.total_cmp(&a.0)
                .then_with(|| a.1.total_cmp(&b.1))
                .then_with(|| a.2.cmp(b.2))
        });
        scored
            .into_iter()
            .take(MAX_SUGGESTIONS)
            .map(|(_, _, id)| id.to_string())
            .collect()
    }

    /// Similarity of two words in `[0, 1]`; words with digits match only exactly.
    fn word_sim(&self, a: &str, ca: &(String, String), b: &str, cb: &(String, String)) -> f64 {
        if same_number(a, b) {
            return 1.0;
        }
        if has_digit(a) || has_digit(b) {
            return 0.0;
        }
        let base = 0.5 * strsim::jaro_winkler(a, b) + 0.5 * strsim::normalized_levenshtein(a, b);
        let phonetic = a.len() >= 3
            && b.len() >= 3
            && !ca.0.is_empty()
            && (ca.0 == cb.0 || (!ca.1.is_empty() && (ca.1 == cb.0 || ca.0 == cb.1)));
        if phonetic { base.max(0.85) } else { base }
    }

    /// Weighted soft F-score of token overlap between query and name, over the tokens
    /// that `use_token` accepts. 1 when neither side has such tokens.
    fn overlap(&self, q: &Name, n: &Name, use_token: impl Fn(&str) -> bool) -> f64 {
        let qi: Vec<usize> = (0..q.tokens.len())
            .filter(|&i| use_token(&q.tokens[i]))
            .collect();
        let ni: Vec<usize> = (0..n.tokens.len())
            .filter(|&i| use_token(&n.tokens[i]))
            .collect();
        if qi.is_empty() && ni.is_empty() {
            return 1.0;
        }
        if qi.is_empty() || ni.is_empty() {
            return 0.0;
        }
        let mut used = vec![false; n.tokens.len()];
        let (mut hit_q, mut hit_n) = (0.0, 0.0);
        for &i in &qi {
            let best = ni
                .iter()
                .filter(|&&j| !used[j])
                .map(|&j| {
                    let s = self.word_sim(&q.tokens[i], &q.codes[i], &n.tokens[j], &n.codes[j]);
                    (j, s)
                })
                .fold(None::<(usize, f64)>, |b, x| match b {
                    Some(b) if b.1 >= x.1 => Some(b),
                    _ => Some(x),
                });
            if let Some((j, s)) = best.filter(|b| b.1 >= WORD_MIN) {
                used[j] = true;
                hit_q += weight(&q.tokens[i]) * s;
                hit_n += weight(&n.tokens[j]) * s;
            }
        }
        let wq: f64 = qi.iter().map(|&i| weight(&q.tokens[i])).sum();
        let wn: f64 = ni.iter().map(|&j| weight(&n.tokens[j])).sum();
        let (p, r) = (hit_q / wq, hit_n / wn);
        if p + r <= 0.0 {
            0.0
        } else {
            2.0 * p * r / (p + r)
        }
    }

    /// Match score of a query against one name, and whether it rests on a partial number.
    fn score(&self, q: &Name, n: &Name) -> (f64, bool) {
        if q.tokens.is_empty() {
            return (0.0, false);
        }
        if q.joined == n.joined {
            return (1.0, false);
        }
        match relate_numbers(&q.numbers(), &n.numbers()) {
            Numbers::Different => (0.0, false),
            Numbers::Partial(base) => (base * self.overlap(q, n, |t| !has_digit(t)), true),
            Numbers::Missing => (0.4 * self.overlap(q, n, |_| true), false),
            relation @ (Numbers::Same | Numbers::NoneAsked) => {
                if q.joined.replace(' ', "") == n.joined.replace(' ', "") {
                    return (0.98, false);
                }
                let tokens = 0.95 * self.overlap(q, n, |_| true);
                let whole = if relation == Numbers::NoneAsked {
                    0.85 * strsim::jaro_winkler(&q.joined, &n.joined)
                        * strsim::normalized_levenshtein(&q.joined, &n.joined).sqrt()
                } else {
                    0.0
                };
                (tokens.max(whole), false)
            }
        }
    }

    /// Suggestion similarity of a query to a name, and the numeric distance of their
    /// numbers (infinite when either has none) as a tie-break.
    fn suggestion_score(&self, q: &Name, n: &Name) -> (f64, f64) {
        let (qn, nn) = (q.numbers(), n.numbers());
        let whole = 0.5 * strsim::jaro_winkler(&q.joined, &n.joined)
            + 0.5 * strsim::normalized_levenshtein(&q.joined, &n.joined);
        match (qn.as_slice(), nn.as_slice()) {
            ([], _) => (self.score(q, n).0.max(whole), f64::INFINITY),
            (_, []) => (0.5 * whole, f64::INFINITY),
            (qs, ns) => {
                let words = self.overlap(q, n, |t| !has_digit(t));
                let qd = qs.join("");
                let nd = ns.join("");
                let digits = strsim::normalized_levenshtein(&qd, &nd);
                let distance = match (qd.parse::<f64>(), nd.parse::<f64>()) {
                    (Ok(a), Ok(b)) => (a - b).abs(),
                    _ => f64::INFINITY,
                };
                let words = if q.tokens.iter().all(|t| has_digit(t)) {
                    1.0
                } else {
                    words
                };
                (0.5 * words + 0.5 * digits, distance)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point2;
    use waymark_maps::destination::Category;

    fn dest(id: &str, name: &str, aliases: &[&str], category: Category) -> Destination {
        Destination::named(id, name, aliases, category, Point2::new(0.0, 0.0))
    }

    fn building() -> Vec<Destination> {
        let mut d: Vec<Destination> = (101..=110)
            .map(|n| {
                dest(
                    &format!("room-{n}"),
                    &format!("Room {n}"),
                    &[],
                    Category::Room,
                )
            })
            .collect();
        d.push(dest(
            "restroom",
            "Restroom",
            &["toilet", "bathroom"],
            Category::Restroom,
        ));
        d.push(dest(
            "fountain",
            "Water fountain",
            &["drinking fountain"],
            Category::WaterFountain,
        ));
        d.push(dest(
            "extinguisher",
            "Fire extinguisher",
            &[],
            Category::FireExtinguisher,
        ));
        d.push(dest("exit", "Main exit", &["front door"], Category::Exit));
        d.push(dest("lab", "Robotics lab", &[], Category::Room));
        d
    }

    fn one(id: &str) -> MatchResult {
        MatchResult::One(id.into())
    }

    #[test]
    fn exact_names_and_spoken_numbers() {
        let m = Matcher::new(&building());
        assert_eq!(m.match_target("room 104"), one("room-104"));
        assert_eq!(m.match_target("Room one oh four"), one("room-104"));
        assert_eq!(m.match_target("room one hundred and four"), one("room-104"));
        assert_eq!(m.match_target("room number 104"), one("room-104"));
        assert_eq!(m.match_target("room one ten"), one("room-110"));
        assert_eq!(m.match_target("104"), one("room-104"));
        assert_eq!(m.match_target("water fountain"), one("fountain"));
        assert_eq!(m.match_target("the main exit"), one("exit"));
    }

    #[test]
    fn numbers_are_not_fuzzy_104_is_not_105() {
        let mut d = building();
        d.retain(|x| x.id != "room-104");
        let m = Matcher::new(&d);
        let r = m.match_target("room 104");
        let MatchResult::None { suggestions } = r else {
            panic!("expected no match, got {r:?}");
        };
        assert_eq!(suggestions, vec!["room-103", "room-105"]);
        let ranked = m.rank("room 104");
        let s105 = ranked.iter().find(|s| s.id == "room-105").map(|s| s.score);
        assert_eq!(s105, Some(0.0));
        // And with both present, each number finds its own room.
        let m = Matcher::new(&building());
        assert_eq!(m.match_target("room 105"), one("room-105"));
        assert_eq!(m.match_target("room one oh five"), one("room-105"));
    }

    #[test]
    fn aliases_fuzzy_and_phonetic() {
        let m = Matcher::new(&building());
        assert_eq!(m.match_target("toilet"), one("restroom"));
        assert_eq!(m.match_target("rest room"), one("restroom"));
        assert_eq!(m.match_target("restrom"), one("restroom"));
        assert_eq!(m.match_target("drinking fountain"), one("fountain"));
        assert_eq!(m.match_target("fire extinguisher"), one("extinguisher"));
        assert_eq!(m.match_target("fire extinguisor"), one("extinguisher"));
        assert_eq!(m.match_target("robotix lab"), one("lab"));
        assert_eq!(m.match_target("robotics"), one("lab"));
        assert_eq!(m.match_target("front door"), one("exit"));
    }

    #[test]
    fn partial_number_is_ambiguous() {
        let m = Matcher::new(&building());
        match m.match_target("room ten") {
            MatchResult::Ambiguous(ids) => {
                assert_eq!(ids[0], "room-110");
                assert!(ids.contains(&"room-101".to_string()), "{ids:?}");
                assert!(ids.len() <= MAX_CHOICES);
            }
            other => panic!("expected ambiguous, got {other:?}"),
        }
    }

    #[test]
    fn same_alias_is_ambiguous_and_among_narrows() {
        let mut d = building();
        d.push(dest(
            "restroom-2",
            "Restroom east",
            &["toilet"],
            Category::Restroom,
        ));
        let m = Matcher::new(&d);
        assert_eq!(
            m.match_target("toilet"),
            MatchResult::Ambiguous(vec!["restroom".into(), "restroom-2".into()])
        );
        let ids = vec!["room-101".to_string(), "room-110".to_string()];
        assert_eq!(m.match_among("110", &ids), one("room-110"));
        assert_eq!(m.match_among("room one oh one", &ids), one("room-101"));
    }

    #[test]
    fn unknown_place_gets_similar_names() {
        let m = Matcher::new(&building());
        assert_eq!(
            m.match_target("room 111"),
            MatchResult::None {
                suggestions: vec!["room-110".into(), "room-101".into()]
            }
        );
        let r = m.match_target("cafeteria");
        assert!(matches!(r, MatchResult::None { .. }), "{r:?}");
    }
}
