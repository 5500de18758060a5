//! The destinations file: the named places of a real map, written by an operator by hand
//! (or by the console), read here, checked, and written back.
//!
//! # Format
//!
//! A YAML mapping with one key, `destinations`, holding a list of entries:
//!
//! ```yaml
//! destinations:
//!   - id: pharmacy            # optional; derived from the name when absent
//!     name: Pharmacy
//!     category: office
//!     position: [14.4, 24.0]  # metres, in the map's frame (ROS map origin)
//!     aliases: [chemist, drug store]
//!     approach: [14.4, 20.5]  # optional: where the wearer stands on arrival
//!     pronunciation: farm a see   # optional
//!     description: The counter is on your left.   # optional, spoken on arrival
//! ```
//!
//! | key | type | default | meaning |
//! |---|---|---|---|
//! | `id` | text | derived from `name` | stable identifier, unique in the file (`room-104`); lowercase letters, digits, `-` and `_` |
//! | `name` | text | **required** | what the place is called and what the wearer says: `Room 104`, `Kitchen` |
//! | `category` | one of `room`, `restroom`, `water_fountain`, `exit`, `elevator`, `stairs`, `fire_extinguisher`, `office`, `other` | **required** | what kind of place it is; "the nearest restroom" asks by category. Case is ignored and `water fountain` / `water-fountain` are accepted |
//! | `position` | `[x, y]`, two finite numbers | **required** | where the place itself is (a door, a fountain on a wall), metres in the map's frame: the frame of the ROS `map.yaml` whose `origin` is the lower-left corner of the image. It may lie in a wall |
//! | `aliases` | list of text | `[]` | other names people use (`toilet`, `bathroom`); two places may share an alias ("restroom"), and then walking distance decides |
//! | `approach` | `[x, y]` | the nearest reachable point to `position` | where the wearer stands on arrival: a free point in front of the door |
//! | `pronunciation` | text | none | how to say the name when the spelling misleads a synthesizer or recognizer (`Doctor Win's office` for `Dr. Wiñ's office`), in words a recognizer knows |
//! | `description` | text | none | a short sentence spoken on arrival for first-time visitors |
//!
//! An optional key may also be given as `~` (null), which means the default. Nothing else
//! is accepted: an unknown key is an error that names the valid ones.
//!
//! **Ids.** An absent `id` is derived from the name by [`derive_id`]: lowercase;
//! apostrophes dropped; every run of other characters that are not letters or digits
//! becomes one `-`, none at either end (`Room 104` → `room-104`, `Men's room` →
//! `mens-room`, `Dr. Win's office` → `dr-wins-office`).
//!
//! **Names** (and pronunciations, aliases) are compared by their letters and digits only,
//! ignoring case, spaces and punctuation ([`name_key`]): `West restroom`, `west  Restroom`
//! and `West-restroom` are the same name.
//!
//! # What is an error, what is a warning
//!
//! Every error of a file is reported at once ([`DestinationsError`] lists them all), each
//! naming the entry (its number in the list, counted from 1, with its name and id when
//! known) and the problem. Errors ([`Problem`]):
//! - YAML syntax errors, with line and column;
//! - a file that is not a mapping with a `destinations` list, or has other top-level keys;
//! - in an entry: an unknown key (named, with the valid ones), a missing `name`,
//!   `category` or `position`, a value of the wrong type, a number that is not finite, an
//!   empty text, an unknown category (the valid ones listed), an id that is not of
//!   lowercase letters, digits, `-` and `_` (or a name from which none can be derived);
//! - across entries: a duplicate id; a duplicate name (a name or pronunciation equal to
//!   another entry's name, pronunciation or id); an alias equal to another entry's name,
//!   pronunciation or id;
//! - against the map ([`super::snap`]): a position (or approach) with no point within
//!   [`super::SnapConfig::max_snap_m`] that the planner can route to.
//!
//! Warnings ([`Warning`]) do not stop anything: an alias with the same words as the
//! entry's own name or pronunciation, or given twice (other spellings, "board room" and
//! "boardroom", are not: a recognizer hears both); an empty list; and from snapping an
//! approach point far from its position, a given approach that had to be moved, a
//! position outside the map, an approach point close to a wall.
//!
//! # Reading and writing
//!
//! [`DestinationsFile::parse`] reads and checks a file without a map;
//! [`super::snap::resolve_text`] reads it and checks it against a map in one pass (every
//! error at once, file and map alike). [`DestinationsFile::to_yaml`] writes a file that
//! parses back to the same entries.

use std::collections::HashMap;
use std::fmt;

use nalgebra::Point2;
use serde_norway::Value;

use super::{Category, Destination};

/// The keys of an entry, in the order [`DestinationsFile::to_yaml`] writes them.
pub const ENTRY_KEYS: [&str; 8] = [
    "id",
    "name",
    "category",
    "position",
    "aliases",
    "approach",
    "pronunciation",
    "description",
];

/// The keys of the file's top level.
pub const FILE_KEYS: [&str; 1] = ["destinations"];

/// One place of a destinations file, as written (see the module docs for each key).
#[derive(Clone, Debug, PartialEq)]
pub struct Entry {
    /// The id as written; `None`: derived from the name ([`Entry::id`]).
    pub id: Option<String>,
    /// What the place is called.
    pub name: String,
    /// What kind of place it is.
    pub category: Category,
    /// Where the place itself is, metres in the map's frame.
    pub position: Point2<f64>,
    /// Other names people use.
    pub aliases: Vec<String>,
    /// Where the wearer stands on arrival, when given.
    pub approach: Option<Point2<f64>>,
    /// How to say the name, when given.
    pub pronunciation: Option<String>,
    /// Spoken on arrival, when given.
    pub description: Option<String>,
}

impl Entry {
    /// A place with a name, a category and a position, and nothing else.
    pub fn new(name: &str, category: Category, position: Point2<f64>) -> Entry {
        Entry {
            id: None,
            name: name.to_owned(),
            category,
            position,
            aliases: Vec::new(),
            approach: None,
            pronunciation: None,
            description: None,
        }
    }

    /// The id: the one written, else [`derive_id`] of the name.
    pub fn id(&self) -> String {
        self.id.clone().unwrap_or_else(|| derive_id(&self.name))
    }

    /// The entry that describes a destination (its nearest marker is not part of a file;
    /// its id is written only when it differs from the one the name gives).
    pub fn from_destination(d: &Destination) -> Entry {
        Entry {
            id: (d.id != derive_id(&d.name)).then(|| d.id.clone()),
            name: d.name.clone(),
            category: d.category,
            position: d.position,
            aliases: d.aliases.clone(),
            approach: d.approach,
            pronunciation: d.pronunciation.clone(),
            description: d.description.clone(),
        }
    }

    /// The destination of this entry as written, not checked against a map (its
    /// `approach` as given; [`super::snap`] chooses one the planner reaches).
    pub fn to_destination(&self) -> Destination {
        Destination {
            id: self.id(),
            name: self.name.clone(),
            aliases: self.aliases.clone(),
            category: self.category,
            position: self.position,
            approach: self.approach,
            pronunciation: self.pronunciation.clone(),
            description: self.description.clone(),
            nearest_marker: None,
        }
    }

    /// The destination of this entry with the approach point chosen for it.
    pub(crate) fn destination_at(&self, approach: Point2<f64>) -> Destination {
        Destination {
            approach: Some(approach),
            ..self.to_destination()
        }
    }

    /// The reference to this entry in messages.
    pub(crate) fn entry_ref(&self, index: usize) -> EntryRef {
        EntryRef {
            index,
            id: Some(self.id()),
            name: Some(self.name.clone()),
        }
    }
}

/// A destinations file: where it came from (for messages) and its entries, in order.
#[derive(Clone, Debug, PartialEq)]
pub struct DestinationsFile {
    /// What messages call the file: its path, or e.g. `console`.
    pub label: String,
    /// The places, in the order of the file.
    pub entries: Vec<Entry>,
}

impl DestinationsFile {
    /// An empty file.
    pub fn new(label: &str) -> DestinationsFile {
        DestinationsFile {
            label: label.to_owned(),
            entries: Vec::new(),
        }
    }

    /// The file that describes these destinations (e.g. a bundle's, for the console to
    /// edit): see [`Entry::from_destination`].
    pub fn from_destinations(label: &str, destinations: &[Destination]) -> DestinationsFile {
        DestinationsFile {
            label: label.to_owned(),
            entries: destinations.iter().map(Entry::from_destination).collect(),
        }
    }

    /// Reads the text of a destinations file and checks it (everything but the map: see
    /// [`super::snap`]). `label` names the file in messages (its path). The error lists
    /// every problem of the file.
    pub fn parse(text: &str, label: &str) -> Result<DestinationsFile, DestinationsError> {
        let lenient = parse_lenient(text);
        if lenient.issues.is_empty() {
            Ok(DestinationsFile {
                label: label.to_owned(),
                entries: lenient.entries.into_iter().map(|(_, e)| e).collect(),
            })
        } else {
            Err(DestinationsError::new(label, lenient.issues))
        }
    }

    /// Checks the entries without a map (what [`DestinationsFile::parse`] checks after
    /// reading, for files made in code): ids, names, aliases, finite numbers and
    /// non-empty texts. Returns the warnings, or every problem.
    pub fn validate(&self) -> Result<Vec<Warning>, DestinationsError> {
        let (issues, warnings) = check_entries(self.entries.iter().enumerate());
        if issues.is_empty() {
            Ok(warnings)
        } else {
            Err(DestinationsError::new(&self.label, issues))
        }
    }

    /// The file as YAML (see the module docs), every entry with the keys it has, in the
    /// order of [`ENTRY_KEYS`]; [`DestinationsFile::parse`] reads it back to the same
    /// entries.
    pub fn to_yaml(&self) -> String {
        let mut out = String::from(
            "# waymark destinations; the format is described in the docs of \
             waymark_maps::destination::file\n",
        );
        if self.entries.is_empty() {
            out.push_str("destinations: []\n");
            return out;
        }
        out.push_str("destinations:\n");
        for e in &self.entries {
            let mut lines: Vec<String> = Vec::new();
            if let Some(id) = &e.id {
                lines.push(format!("id: {}", yaml_text(id)));
            }
            lines.push(format!("name: {}", yaml_text(&e.name)));
            lines.push(format!("category: {}", e.category.as_str()));
            lines.push(format!("position: {}", yaml_point(e.position)));
            if !e.aliases.is_empty() {
                let list: Vec<String> = e.aliases.iter().map(|a| yaml_text(a)).collect();
                lines.push(format!("aliases: [{}]", list.join(", ")));
            }
            if let Some(a) = e.approach {
                lines.push(format!("approach: {}", yaml_point(a)));
            }
            if let Some(p) = &e.pronunciation {
                lines.push(format!("pronunciation: {}", yaml_text(p)));
            }
            if let Some(d) = &e.description {
                lines.push(format!("description: {}", yaml_text(d)));
            }
            for (i, line) in lines.iter().enumerate() {
                out.push_str(if i == 0 { "  - " } else { "    " });
                out.push_str(line);
                out.push('\n');
            }
        }
        out
    }
}

/// The id a name gives (see *Ids* in the module docs): `Room 104` → `room-104`. Empty
/// when the name has no letter or digit.
///
/// ```
/// use waymark_maps::destination::file::derive_id;
/// assert_eq!(derive_id("Room 104"), "room-104");
/// assert_eq!(derive_id("Men's room"), "mens-room");
/// assert_eq!(derive_id("  Dr. Win's office!"), "dr-wins-office");
/// ```
pub fn derive_id(name: &str) -> String {
    let mut out = String::new();
    let mut gap = false;
    for c in name.chars() {
        if c == '\'' || c == '’' {
            continue;
        }
        if c.is_alphanumeric() {
            if gap && !out.is_empty() {
                out.push('-');
            }
            gap = false;
            out.extend(c.to_lowercase());
        } else {
            gap = true;
        }
    }
    out
}

/// True when `id` is a valid id: not empty; lowercase letters, digits, `-` and `_`.
pub fn is_valid_id(id: &str) -> bool {
    !id.is_empty()
        && id
            .chars()
            .all(|c| (c.is_alphanumeric() && !c.is_uppercase()) || c == '-' || c == '_')
}

/// What names are compared by: their letters and digits, lowercase (see *Names* in the
/// module docs).
///
/// ```
/// use waymark_maps::destination::file::name_key;
/// assert_eq!(name_key("West  Restroom"), name_key("west-restroom"));
/// ```
pub fn name_key(text: &str) -> String {
    text.chars()
        .filter(|c| c.is_alphanumeric())
        .flat_map(char::to_lowercase)
        .collect()
}

/// The words of a text, lowercase, separated by single spaces: what makes two aliases of
/// one entry the same.
fn words_key(text: &str) -> String {
    text.split_whitespace()
        .map(str::to_lowercase)
        .collect::<Vec<_>>()
        .join(" ")
}

// ---------------------------------------------------------------------------------------
// Errors and warnings

/// Which entry of a file a problem or warning is about.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EntryRef {
    /// Position in the `destinations` list, counted from 0 (messages count from 1).
    pub index: usize,
    /// The id (written or derived), when known.
    pub id: Option<String>,
    /// The name, when known.
    pub name: Option<String>,
}

impl fmt::Display for EntryRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "entry {}", self.index + 1)?;
        match (&self.name, &self.id) {
            (Some(n), Some(id)) => write!(f, " ({n:?}, id `{id}`)"),
            (Some(n), None) => write!(f, " ({n:?})"),
            (None, Some(id)) => write!(f, " (id `{id}`)"),
            (None, None) => Ok(()),
        }
    }
}

/// Which text of an entry a name problem is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Field {
    /// The `id`.
    Id,
    /// The `name`.
    Name,
    /// The `pronunciation`.
    Pronunciation,
    /// One of the `aliases`.
    Alias,
}

impl fmt::Display for Field {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Field::Id => "id",
            Field::Name => "name",
            Field::Pronunciation => "pronunciation",
            Field::Alias => "alias",
        })
    }
}

/// A point in messages: `(14.40, 24.00)`.
pub(crate) struct Xy(pub(crate) Point2<f64>);

impl fmt::Display for Xy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "({:.2}, {:.2})", self.0.x, self.0.y)
    }
}

/// ` (did you mean `x`?)` or nothing.
struct Suggestion(Option<&'static str>);

impl fmt::Display for Suggestion {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            Some(s) => write!(f, " (did you mean `{s}`?)"),
            None => Ok(()),
        }
    }
}

/// `a, b, c`.
struct List(&'static [&'static str]);

impl fmt::Display for List {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0.join(", "))
    }
}

/// The names of every category, for messages.
const CATEGORY_NAMES: [&str; 9] = [
    "room",
    "restroom",
    "water_fountain",
    "exit",
    "elevator",
    "stairs",
    "fire_extinguisher",
    "office",
    "other",
];

/// One problem of a destinations file. Each is fixed by editing the file (or, for the
/// map problems, the positions); retrying without a change gives the same problem.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Problem {
    /// The text is not valid YAML.
    #[error("YAML syntax error at line {line}, column {column}: {message}")]
    Syntax {
        /// Line of the error, from 1 (0: unknown).
        line: usize,
        /// Column of the error, from 1 (0: unknown).
        column: usize,
        /// What the YAML reader said.
        message: String,
    },
    /// The file is not a mapping with a `destinations` list.
    #[error(
        "the file must be a mapping with the key `destinations` holding a list of entries \
         (`destinations:` then `  - name: …` lines); found {found}"
    )]
    Layout {
        /// What was found instead.
        found: String,
    },
    /// A key that the format does not have.
    #[error("unknown key `{key}`{suggestion}; the valid keys are: {valid}", suggestion = Suggestion(*.suggestion), valid = List(.valid))]
    UnknownKey {
        /// The key as written.
        key: String,
        /// The keys allowed where it was found.
        valid: &'static [&'static str],
        /// A valid key close to it.
        suggestion: Option<&'static str>,
    },
    /// A required key is absent.
    #[error("`{key}` is missing ({hint})")]
    MissingKey {
        /// The key.
        key: &'static str,
        /// What it holds, with an example.
        hint: &'static str,
    },
    /// A value of the wrong type.
    #[error("`{key}` must be {expected}; found {found}")]
    WrongType {
        /// The key (`aliases[2]` for an element of a list).
        key: String,
        /// What it must be.
        expected: &'static str,
        /// What was found.
        found: String,
    },
    /// A number that is not finite (`.nan`, `.inf`).
    #[error("`{key}` must be finite numbers of metres; found {found}")]
    NotFinite {
        /// The key.
        key: &'static str,
        /// The value as read.
        found: String,
    },
    /// A text that is empty or only spaces.
    #[error("`{key}` is empty")]
    EmptyText {
        /// The key (`aliases[2]` for an element of a list).
        key: String,
    },
    /// A category that does not exist.
    #[error("unknown category `{given}`{suggestion}; the categories are: {valid}", suggestion = Suggestion(*.suggestion), valid = List(&CATEGORY_NAMES))]
    UnknownCategory {
        /// The category as written.
        given: String,
        /// A category close to it.
        suggestion: Option<&'static str>,
    },
    /// An id with other characters than lowercase letters, digits, `-` and `_`.
    #[error(
        "the id `{id}` may hold only lowercase letters, digits, `-` and `_`{}",
        match .suggestion.as_str() { "" => String::new(), s => format!(" (e.g. `{s}`)") }
    )]
    BadId {
        /// The id as written.
        id: String,
        /// A valid id made from it (empty when none can be made).
        suggestion: String,
    },
    /// No `id` is given and the name has no letter or digit to make one from.
    #[error("no id can be made from the name {name:?} (it has no letter or digit); give an `id`")]
    NoId {
        /// The name.
        name: String,
    },
    /// Two entries have the same id.
    #[error("the id `{id}` is already the id of {other}")]
    DuplicateId {
        /// The id.
        id: String,
        /// The entry that has it first.
        other: EntryRef,
    },
    /// A name (or pronunciation) that another entry already has as its name,
    /// pronunciation or id (compared by [`name_key`]).
    #[error(
        "its {field} {text:?} is already the {other_field} of {other} (names are compared \
         ignoring case, spaces and punctuation)"
    )]
    DuplicateName {
        /// Which text of this entry: its name or pronunciation.
        field: Field,
        /// The text.
        text: String,
        /// The other entry.
        other: EntryRef,
        /// Which text of the other entry it equals.
        other_field: Field,
    },
    /// An alias that is another entry's name, pronunciation or id.
    #[error(
        "its alias {alias:?} is the {other_field} of {other}: an alias may be shared with \
         other destinations' aliases, but not be another destination's name, \
         pronunciation or id"
    )]
    AliasCollides {
        /// The alias.
        alias: String,
        /// The other entry.
        other: EntryRef,
        /// Which text of the other entry it equals.
        other_field: Field,
    },
    /// No point near the position (or the given approach) can be routed to.
    #[error(
        "no point within {radius_m} m of its {what} {at} can be reached by the planner: {reason}",
        at = Xy(*.at)
    )]
    Unreachable {
        /// `position` or `approach`.
        what: &'static str,
        /// The point searched around.
        at: Point2<f64>,
        /// The search radius, metres.
        radius_m: f64,
        /// Why not: no free cell there, or what the planner said about the nearest one.
        reason: String,
    },
    /// The map has no path graph, so nothing can be reached.
    #[error("the map has no path graph, so no destination can be reached")]
    NoPathGraph,
}

/// A problem and the entry it is about (none for problems of the whole file).
#[derive(Clone, Debug, PartialEq)]
pub struct Issue {
    /// The entry, `None` for the whole file.
    pub entry: Option<EntryRef>,
    /// What is wrong.
    pub problem: Problem,
}

impl fmt::Display for Issue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.entry {
            Some(e) => write!(f, "{e}: {}", self.problem),
            None => write!(f, "{}", self.problem),
        }
    }
}

/// Everything wrong with a destinations file: every problem, each with its entry.
#[derive(Clone, Debug, PartialEq)]
pub struct DestinationsError {
    /// The file, as the caller named it.
    pub label: String,
    /// The problems, in the order of the file (problems of the whole file first).
    pub issues: Vec<Issue>,
}

impl DestinationsError {
    pub(crate) fn new(label: &str, mut issues: Vec<Issue>) -> DestinationsError {
        issues.sort_by_key(|i| i.entry.as_ref().map_or(0, |e| e.index + 1));
        DestinationsError {
            label: label.to_owned(),
            issues,
        }
    }
}

impl fmt::Display for DestinationsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let n = self.issues.len();
        write!(
            f,
            "{n} problem{} in the destinations file {}:",
            if n == 1 { "" } else { "s" },
            self.label
        )?;
        for issue in &self.issues {
            write!(f, "\n  - {issue}")?;
        }
        Ok(())
    }
}

impl std::error::Error for DestinationsError {}

/// Something worth the operator's attention that does not stop the file from being used.
#[derive(Clone, Debug, PartialEq)]
pub struct Warning {
    /// The entry, `None` for the whole file.
    pub entry: Option<EntryRef>,
    /// What it is.
    pub kind: WarningKind,
}

impl fmt::Display for Warning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.entry {
            Some(e) => write!(f, "{e}: {}", self.kind),
            None => write!(f, "{}", self.kind),
        }
    }
}

/// The kinds of [`Warning`].
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum WarningKind {
    /// The file has no entries.
    #[error("the file has no destinations")]
    NoDestinations,
    /// An alias with the same words as the entry's own name or pronunciation (ignoring
    /// case): it adds nothing.
    #[error("the alias {alias:?} is the same as its {field}; it adds nothing")]
    AliasIsOwnName {
        /// The alias.
        alias: String,
        /// `name` or `pronunciation`.
        field: Field,
    },
    /// An alias given twice in one entry (the same words, ignoring case).
    #[error("the alias {alias:?} is given twice")]
    RepeatedAlias {
        /// The alias.
        alias: String,
    },
    /// The position lies outside the map (an approach point inside was found).
    #[error("its position {} is outside the map", Xy(*.position))]
    PositionOutsideMap {
        /// The position.
        position: Point2<f64>,
    },
    /// No approach was given and the nearest point the planner can route to is far from
    /// the position: the position may be wrong.
    #[error(
        "the nearest point the planner can route to is {distance_m:.2} m from its position \
         {}, at {}; check the position or give an `approach`",
        Xy(*.position), Xy(*.approach)
    )]
    FarSnap {
        /// The position.
        position: Point2<f64>,
        /// The approach point chosen.
        approach: Point2<f64>,
        /// Distance between them, metres.
        distance_m: f64,
    },
    /// The given approach could not be used as it is and was moved.
    #[error(
        "its approach {} {reason}; moved {distance_m:.2} m to {}",
        Xy(*.given), Xy(*.approach)
    )]
    ApproachMoved {
        /// The approach as written.
        given: Point2<f64>,
        /// The approach point chosen instead.
        approach: Point2<f64>,
        /// Distance between them, metres.
        distance_m: f64,
        /// Why the given one was not used.
        reason: String,
    },
    /// The approach point is far from the position (the wearer arrives that far from the
    /// place).
    #[error(
        "its approach point {} is {distance_m:.2} m from its position {}; is it the right \
         point?",
        Xy(*.approach), Xy(*.position)
    )]
    ApproachFar {
        /// The position.
        position: Point2<f64>,
        /// The approach point.
        approach: Point2<f64>,
        /// Distance between them, metres.
        distance_m: f64,
    },
    /// The approach point is closer to a wall than a wearer needs.
    #[error(
        "its approach point {} is only {clearance_m:.2} m from a wall or unknown space (a \
         wearer needs {wanted_m:.2} m, and marker coverage is planned only there)",
        Xy(*.approach)
    )]
    TightApproach {
        /// The approach point.
        approach: Point2<f64>,
        /// Its clearance, metres.
        clearance_m: f64,
        /// The clearance asked for, metres.
        wanted_m: f64,
    },
}

// ---------------------------------------------------------------------------------------
// Reading

/// A file read leniently: the entries that are complete (with their index in the file),
/// every problem and every warning of the text.
pub(crate) struct Lenient {
    pub(crate) entries: Vec<(usize, Entry)>,
    pub(crate) issues: Vec<Issue>,
    pub(crate) warnings: Vec<Warning>,
}

/// The names of an entry, as far as they could be read: what the checks across entries
/// compare.
struct Names<'a> {
    index: usize,
    /// The written id when valid, else the derived one (when the name is known).
    id: Option<String>,
    /// Whether `id` was written (a derived id collides only as a name would).
    id_written: bool,
    name: Option<&'a str>,
    pronunciation: Option<&'a str>,
    aliases: &'a [String],
}

impl Names<'_> {
    fn entry_ref(&self) -> EntryRef {
        EntryRef {
            index: self.index,
            id: self.id.clone(),
            name: self.name.map(str::to_owned),
        }
    }
}

/// An entry being read: every key that could be read (an entry with a problem is not
/// used, but its names still take part in the checks across entries).
#[derive(Default)]
struct Partial {
    id: Option<String>,
    name: Option<String>,
    category: Option<Category>,
    position: Option<Point2<f64>>,
    aliases: Vec<String>,
    approach: Option<Point2<f64>>,
    pronunciation: Option<String>,
    description: Option<String>,
}

/// Reads every entry it can and collects every problem.
pub(crate) fn parse_lenient(text: &str) -> Lenient {
    let mut issues = Vec::new();
    let whole = |problem| Issue {
        entry: None,
        problem,
    };
    let root: Value = match serde_norway::from_str(text) {
        Ok(v) => v,
        Err(e) => {
            let (line, column) = e.location().map_or((0, 0), |l| (l.line(), l.column()));
            issues.push(whole(Problem::Syntax {
                line,
                column,
                message: without_location(&e.to_string()),
            }));
            return Lenient {
                entries: Vec::new(),
                issues,
                warnings: Vec::new(),
            };
        }
    };
    let list = match &root {
        Value::Mapping(m) => {
            let mut list = None;
            for (k, v) in m {
                match k.as_str() {
                    Some("destinations") => list = Some(v),
                    _ => issues.push(whole(unknown_key(&describe_key(k), &FILE_KEYS))),
                }
            }
            match list {
                Some(Value::Sequence(s)) => Some(s.as_slice()),
                Some(Value::Null) => Some(&[][..]),
                Some(other) => {
                    issues.push(whole(Problem::WrongType {
                        key: "destinations".into(),
                        expected: "a list of entries (`  - name: …` lines)",
                        found: describe(other),
                    }));
                    None
                }
                None => {
                    issues.push(whole(Problem::MissingKey {
                        key: "destinations",
                        hint: "the list of entries: `destinations:` then `  - name: …` lines",
                    }));
                    None
                }
            }
        }
        Value::Null => {
            issues.push(whole(Problem::Layout {
                found: "nothing (the file is empty)".into(),
            }));
            None
        }
        other => {
            issues.push(whole(Problem::Layout {
                found: describe(other),
            }));
            None
        }
    };
    let list = list.unwrap_or(&[]);
    let partials: Vec<Partial> = list
        .iter()
        .enumerate()
        .map(|(index, v)| read_entry(index, v, &mut issues))
        .collect();

    // Checks across entries, on what could be read.
    let names: Vec<Names<'_>> = partials
        .iter()
        .enumerate()
        .map(|(index, p)| names_of(index, p))
        .collect();
    let mut warnings = Vec::new();
    check_names(&names, &mut issues, &mut warnings);
    if list.is_empty() && issues.is_empty() {
        warnings.push(Warning {
            entry: None,
            kind: WarningKind::NoDestinations,
        });
    }
    let failed: std::collections::HashSet<usize> = issues
        .iter()
        .filter_map(|i| i.entry.as_ref().map(|e| e.index))
        .collect();
    let entries = partials
        .into_iter()
        .enumerate()
        .filter(|(index, _)| !failed.contains(index))
        .filter_map(|(index, p)| {
            Some((
                index,
                Entry {
                    id: p.id,
                    name: p.name?,
                    category: p.category?,
                    position: p.position?,
                    aliases: p.aliases,
                    approach: p.approach,
                    pronunciation: p.pronunciation,
                    description: p.description,
                },
            ))
        })
        .collect();
    Lenient {
        entries,
        issues,
        warnings,
    }
}

/// The names of an entry for [`check_names`].
fn names_of(index: usize, p: &Partial) -> Names<'_> {
    let id = match p.id.as_deref() {
        Some(id) if is_valid_id(id) => Some(id.to_owned()),
        Some(_) => None,
        None => p.name.as_deref().map(derive_id).filter(|d| !d.is_empty()),
    };
    Names {
        index,
        id,
        id_written: p.id.is_some(),
        name: p.name.as_deref(),
        pronunciation: p.pronunciation.as_deref(),
        aliases: &p.aliases,
    }
}

/// The message of a YAML error without the ` at line L column C` that [`Problem::Syntax`]
/// says itself.
fn without_location(message: &str) -> String {
    let Some(start) = message.find(" at line ") else {
        return message.to_owned();
    };
    let rest = &message[start + " at line ".len()..];
    // "L column C" then the rest (", while parsing …").
    let end = rest
        .find(|c: char| !(c.is_ascii_digit() || c == ' ' || c.is_ascii_alphabetic()))
        .unwrap_or(rest.len());
    format!("{}{}", &message[..start], &rest[end..])
}

/// Reads one entry; problems go to `issues`.
fn read_entry(index: usize, v: &Value, issues: &mut Vec<Issue>) -> Partial {
    let mut p = Partial::default();
    let mut local: Vec<Problem> = Vec::new();
    let Value::Mapping(m) = v else {
        issues.push(Issue {
            entry: Some(EntryRef {
                index,
                id: None,
                name: None,
            }),
            problem: Problem::WrongType {
                key: "entry".into(),
                expected: "a mapping of keys (`name: …`, `category: …`, `position: […]`)",
                found: describe(v),
            },
        });
        return p;
    };
    for (k, value) in m {
        let Some(key) = k.as_str() else {
            local.push(unknown_key(&describe_key(k), &ENTRY_KEYS));
            continue;
        };
        match key {
            "id" => p.id = optional_text(key, value, &mut local),
            "name" => p.name = required_text(key, value, &mut local),
            "category" => p.category = category(value, &mut local),
            "position" => p.position = point("position", value, &mut local),
            "approach" if !value.is_null() => p.approach = point("approach", value, &mut local),
            "approach" => {}
            "aliases" => p.aliases = aliases(value, &mut local),
            "pronunciation" => p.pronunciation = optional_text(key, value, &mut local),
            "description" => p.description = optional_text(key, value, &mut local),
            other => local.push(unknown_key(other, &ENTRY_KEYS)),
        }
    }
    if p.name.is_none() && m.get("name").is_none() {
        local.push(Problem::MissingKey {
            key: "name",
            hint: "what the place is called and what the wearer says, e.g. `name: Pharmacy`",
        });
    }
    if p.category.is_none() && m.get("category").is_none() {
        local.push(Problem::MissingKey {
            key: "category",
            hint: "one of room, restroom, water_fountain, exit, elevator, stairs, \
                   fire_extinguisher, office, other",
        });
    }
    if p.position.is_none() && m.get("position").is_none() {
        local.push(Problem::MissingKey {
            key: "position",
            hint: "where the place is, metres in the map's frame, e.g. `position: [14.4, 24.0]`",
        });
    }
    if let Some(id) = &p.id
        && !is_valid_id(id)
    {
        local.push(Problem::BadId {
            id: id.clone(),
            suggestion: derive_id(id),
        });
    }
    if p.id.is_none()
        && let Some(name) = &p.name
        && derive_id(name).is_empty()
    {
        local.push(Problem::NoId { name: name.clone() });
    }
    if !local.is_empty() {
        let entry = names_of(index, &p).entry_ref();
        issues.extend(local.into_iter().map(|problem| Issue {
            entry: Some(entry.clone()),
            problem,
        }));
    }
    p
}

/// The problem of an unknown key, with a close valid one.
fn unknown_key(key: &str, valid: &'static [&'static str]) -> Problem {
    Problem::UnknownKey {
        key: key.to_owned(),
        valid,
        suggestion: closest(key, valid),
    }
}

/// The entry of `list` nearest to `text` by edit distance (ignoring case), when it is
/// near enough to be a typo.
fn closest(text: &str, list: &'static [&'static str]) -> Option<&'static str> {
    let lower = text.to_lowercase();
    list.iter()
        .map(|c| (edit_distance(&lower, c), *c))
        .filter(|&(d, c)| d <= 2.max(c.len() / 3) && d < c.len())
        .min_by_key(|&(d, _)| d)
        .map(|(_, c)| c)
}

/// Levenshtein distance between two strings, in characters.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut prev = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let cost = usize::from(ca != cb);
            let next = (row[j + 1] + 1).min(row[j] + 1).min(prev + cost);
            prev = row[j + 1];
            row[j + 1] = next;
        }
    }
    row[b.len()]
}

/// A value for messages: `the number 3`, `a list`, `the text "x"`.
fn describe(v: &Value) -> String {
    match v {
        Value::Null => "nothing".into(),
        Value::Bool(b) => format!("`{b}`"),
        Value::Number(n) => format!("the number {n}"),
        Value::String(s) => format!("the text {s:?}"),
        Value::Sequence(s) => format!("a list of {}", s.len()),
        Value::Mapping(_) => "a mapping".into(),
        Value::Tagged(t) => format!("a value tagged {}", t.tag),
    }
}

/// A mapping key for messages.
fn describe_key(k: &Value) -> String {
    match k {
        Value::String(s) => s.clone(),
        Value::Number(n) => n.to_string(),
        Value::Bool(b) => b.to_string(),
        other => describe(other),
    }
}

/// A text value (required): problems for anything else.
fn required_text(key: &str, v: &Value, out: &mut Vec<Problem>) -> Option<String> {
    match v {
        Value::String(s) if s.trim().is_empty() => {
            out.push(Problem::EmptyText { key: key.into() });
            None
        }
        Value::String(s) => Some(s.clone()),
        other => {
            out.push(Problem::WrongType {
                key: key.into(),
                expected: "a text (put it in quotes if it looks like a number or yes/no)",
                found: describe(other),
            });
            None
        }
    }
}

/// A text value where `~` means absent.
fn optional_text(key: &str, v: &Value, out: &mut Vec<Problem>) -> Option<String> {
    if v.is_null() {
        None
    } else {
        required_text(key, v, out)
    }
}

/// The category of an entry.
fn category(v: &Value, out: &mut Vec<Problem>) -> Option<Category> {
    let Value::String(s) = v else {
        out.push(Problem::WrongType {
            key: "category".into(),
            expected: "one of room, restroom, water_fountain, exit, elevator, stairs, \
                       fire_extinguisher, office, other",
            found: describe(v),
        });
        return None;
    };
    let c = Category::from_name(s);
    if c.is_none() {
        let normal = s.trim().to_lowercase().replace([' ', '-'], "_");
        out.push(Problem::UnknownCategory {
            given: s.clone(),
            suggestion: closest(&normal, &CATEGORY_NAMES),
        });
    }
    c
}

/// A point `[x, y]`: two finite numbers.
fn point(key: &'static str, v: &Value, out: &mut Vec<Problem>) -> Option<Point2<f64>> {
    let wrong = |out: &mut Vec<Problem>| {
        out.push(Problem::WrongType {
            key: key.into(),
            expected: "two numbers of metres, `[x, y]`",
            found: describe(v),
        });
        None
    };
    let Value::Sequence(s) = v else {
        return wrong(out);
    };
    let numbers: Option<Vec<f64>> = s
        .iter()
        .map(|x| match x {
            Value::Number(n) => n.as_f64(),
            _ => None,
        })
        .collect();
    match numbers.as_deref() {
        Some(&[x, y]) if x.is_finite() && y.is_finite() => Some(Point2::new(x, y)),
        Some(&[x, y]) => {
            out.push(Problem::NotFinite {
                key,
                found: format!("[{x}, {y}]"),
            });
            None
        }
        _ => wrong(out),
    }
}

/// The aliases: a list of texts (`~` is none).
fn aliases(v: &Value, out: &mut Vec<Problem>) -> Vec<String> {
    match v {
        Value::Null => Vec::new(),
        Value::Sequence(s) => s
            .iter()
            .enumerate()
            .filter_map(|(i, a)| required_text(&format!("aliases[{}]", i + 1), a, out))
            .collect(),
        other => {
            out.push(Problem::WrongType {
                key: "aliases".into(),
                expected: "a list of texts, e.g. `aliases: [chemist, drug store]`",
                found: describe(other),
            });
            Vec::new()
        }
    }
}

// ---------------------------------------------------------------------------------------
// Checks

/// The checks of typed entries (finite numbers, texts, ids, then names across entries).
pub(crate) fn check_entries<'a>(
    entries: impl Iterator<Item = (usize, &'a Entry)> + Clone,
) -> (Vec<Issue>, Vec<Warning>) {
    let mut issues = Vec::new();
    let mut partials = Vec::new();
    let mut any = false;
    for (index, e) in entries {
        any = true;
        let mut local = Vec::new();
        for (key, p) in [("position", Some(e.position)), ("approach", e.approach)] {
            if let Some(p) = p
                && !(p.x.is_finite() && p.y.is_finite())
            {
                local.push(Problem::NotFinite {
                    key,
                    found: format!("[{}, {}]", p.x, p.y),
                });
            }
        }
        let mut texts: Vec<(String, &str)> = vec![("name".into(), e.name.as_str())];
        texts.extend(
            e.pronunciation
                .iter()
                .map(|p| ("pronunciation".into(), p.as_str())),
        );
        texts.extend(
            e.description
                .iter()
                .map(|d| ("description".into(), d.as_str())),
        );
        for (i, a) in e.aliases.iter().enumerate() {
            texts.push((format!("aliases[{}]", i + 1), a.as_str()));
        }
        for (key, t) in texts {
            if t.trim().is_empty() {
                local.push(Problem::EmptyText { key });
            }
        }
        match &e.id {
            Some(id) if !is_valid_id(id) => local.push(Problem::BadId {
                id: id.clone(),
                suggestion: derive_id(id),
            }),
            None if derive_id(&e.name).is_empty() => local.push(Problem::NoId {
                name: e.name.clone(),
            }),
            _ => {}
        }
        let partial = Partial {
            id: e.id.clone(),
            name: Some(e.name.clone()),
            pronunciation: e.pronunciation.clone(),
            aliases: e.aliases.clone(),
            ..Partial::default()
        };
        if !local.is_empty() {
            let r = names_of(index, &partial).entry_ref();
            issues.extend(local.into_iter().map(|problem| Issue {
                entry: Some(r.clone()),
                problem,
            }));
        }
        partials.push((index, partial));
    }
    let names: Vec<Names<'_>> = partials
        .iter()
        .map(|(index, p)| names_of(*index, p))
        .collect();
    let mut warnings = Vec::new();
    check_names(&names, &mut issues, &mut warnings);
    if !any {
        warnings.push(Warning {
            entry: None,
            kind: WarningKind::NoDestinations,
        });
    }
    (issues, warnings)
}

/// Duplicate ids and names, aliases that collide, redundant aliases.
fn check_names(names: &[Names<'_>], issues: &mut Vec<Issue>, warnings: &mut Vec<Warning>) {
    // Written and derived ids must be unique.
    let mut ids: HashMap<&str, usize> = HashMap::new();
    for (k, n) in names.iter().enumerate() {
        let Some(id) = n.id.as_deref() else { continue };
        match ids.get(id) {
            // Two derived ids are equal only when the names are: reported as names.
            Some(&first) if !n.id_written && !names[first].id_written => {}
            Some(&first) => issues.push(Issue {
                entry: Some(n.entry_ref()),
                problem: Problem::DuplicateId {
                    id: id.to_owned(),
                    other: names[first].entry_ref(),
                },
            }),
            None => {
                ids.insert(id, k);
            }
        }
    }
    // Names, pronunciations and written ids, by key: the first entry that has each.
    let mut owners: HashMap<String, (usize, Field)> = HashMap::new();
    for (k, n) in names.iter().enumerate() {
        let own = [
            (Field::Name, n.name),
            (Field::Pronunciation, n.pronunciation),
        ];
        for (field, text) in own {
            let Some(text) = text else { continue };
            let key = name_key(text);
            if key.is_empty() {
                continue;
            }
            match owners.get(&key) {
                Some(&(first, other_field)) if first != k => issues.push(Issue {
                    entry: Some(n.entry_ref()),
                    problem: Problem::DuplicateName {
                        field,
                        text: text.to_owned(),
                        other: names[first].entry_ref(),
                        other_field,
                    },
                }),
                Some(_) => {}
                None => {
                    owners.insert(key, (k, field));
                }
            }
        }
    }
    // Written ids are spoken by nobody but are typed (`--from`, the console): a name
    // equal to another entry's id is a duplicate name too. (A derived id is its own
    // name's key, already compared above.)
    for (k, n) in names.iter().enumerate() {
        if !n.id_written {
            continue;
        }
        let Some(id) = n.id.as_deref() else { continue };
        let Some(&(first, field)) = owners.get(&name_key(id)) else {
            continue;
        };
        let other = &names[first];
        // The same id on both is a duplicate id, reported above.
        if first == k || other.id.as_deref() == Some(id) {
            continue;
        }
        let other_text = match field {
            Field::Pronunciation => other.pronunciation,
            _ => other.name,
        }
        .unwrap_or_default()
        .to_owned();
        // The later entry of the two is the one at fault.
        let issue = if k > first {
            Issue {
                entry: Some(n.entry_ref()),
                problem: Problem::DuplicateName {
                    field: Field::Id,
                    text: id.to_owned(),
                    other: other.entry_ref(),
                    other_field: field,
                },
            }
        } else {
            Issue {
                entry: Some(other.entry_ref()),
                problem: Problem::DuplicateName {
                    field,
                    text: other_text,
                    other: n.entry_ref(),
                    other_field: Field::Id,
                },
            }
        };
        issues.push(issue);
    }
    let id_owner: HashMap<String, usize> = names
        .iter()
        .enumerate()
        .filter_map(|(k, n)| n.id.as_deref().map(|id| (name_key(id), k)))
        .collect();
    for (k, n) in names.iter().enumerate() {
        // Within an entry, other spellings of the same name ("board room", "boardroom")
        // are useful to a recognizer: only the same words are redundant.
        let own: Vec<(String, Field)> = [
            (n.name, Field::Name),
            (n.pronunciation, Field::Pronunciation),
        ]
        .into_iter()
        .filter_map(|(t, f)| t.map(|t| (words_key(t), f)))
        .collect();
        let mut seen: Vec<String> = Vec::new();
        for alias in n.aliases {
            let key = name_key(alias);
            if key.is_empty() {
                continue;
            }
            let words = words_key(alias);
            if seen.contains(&words) {
                warnings.push(Warning {
                    entry: Some(n.entry_ref()),
                    kind: WarningKind::RepeatedAlias {
                        alias: alias.clone(),
                    },
                });
                continue;
            }
            seen.push(words.clone());
            if let Some((_, field)) = own.iter().find(|(w, _)| *w == words) {
                warnings.push(Warning {
                    entry: Some(n.entry_ref()),
                    kind: WarningKind::AliasIsOwnName {
                        alias: alias.clone(),
                        field: *field,
                    },
                });
                continue;
            }
            let collision = match owners.get(&key) {
                Some(&(first, field)) => Some((first, field)),
                None => id_owner.get(&key).map(|&i| (i, Field::Id)),
            };
            match collision {
                // Another spelling of its own name, or its own id (ids are not spoken).
                Some((other, _)) if other == k => {}
                Some((other, other_field)) => issues.push(Issue {
                    entry: Some(n.entry_ref()),
                    problem: Problem::AliasCollides {
                        alias: alias.clone(),
                        other: names[other].entry_ref(),
                        other_field,
                    },
                }),
                None => {}
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// Writing

/// Words a YAML reader takes for something else than text.
const YAML_RESERVED: [&str; 14] = [
    "true", "false", "yes", "no", "on", "off", "y", "n", "null", "nan", "inf", "infinity", "~", "",
];

/// A text as a YAML scalar: plain when that is safe in block and flow context, else
/// double-quoted with escapes.
fn yaml_text(s: &str) -> String {
    let plain = s.chars().next().is_some_and(char::is_alphabetic)
        && !s.ends_with(' ')
        && s.chars().all(|c| {
            c.is_ascii_alphanumeric()
                || " '-._()".contains(c)
                || (!c.is_ascii() && c.is_alphanumeric())
        })
        && !YAML_RESERVED.contains(&s.to_lowercase().as_str());
    if plain {
        return s.to_owned();
    }
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            ' '..='~' => out.push(c),
            c if (c as u32) >= 0xA0
                && !matches!(c as u32, 0x2028 | 0x2029 | 0xFEFF | 0xFFFE | 0xFFFF) =>
            {
                out.push(c);
            }
            c if (c as u32) <= 0xFFFF => out.push_str(&format!("\\u{:04X}", c as u32)),
            c => out.push_str(&format!("\\U{:08X}", c as u32)),
        }
    }
    out.push('"');
    out
}

/// A number as YAML reads it back exactly (a float in YAML 1.1 and 1.2).
fn yaml_number(v: f64) -> String {
    let s = format!("{v:?}");
    match s.split_once('e') {
        Some((mantissa, exp)) => {
            let mantissa = if mantissa.contains('.') {
                mantissa.to_owned()
            } else {
                format!("{mantissa}.0")
            };
            let sign = if exp.starts_with('-') { "" } else { "+" };
            format!("{mantissa}e{sign}{exp}")
        }
        None => s,
    }
}

/// A point as `[x, y]`.
fn yaml_point(p: Point2<f64>) -> String {
    format!("[{}, {}]", yaml_number(p.x), yaml_number(p.y))
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;

    /// The example of the module docs.
    const EXAMPLE: &str = "\
destinations:
  - id: pharmacy            # optional; derived from the name when absent
    name: Pharmacy
    category: office
    position: [14.4, 24.0]  # metres, in the map's frame (ROS map origin)
    aliases: [chemist, drug store]
    approach: [14.4, 20.5]  # optional: where the wearer stands on arrival
    pronunciation: farm a see   # optional
    description: The counter is on your left.   # optional, spoken on arrival
  - name: Room 104
    category: Room
    position: [3, -2.5]
";

    fn parse(text: &str) -> Result<DestinationsFile, DestinationsError> {
        DestinationsFile::parse(text, "sites/test/destinations.yaml")
    }

    /// The problems of a text that must not parse, as `(entry number from 1 or 0, problem)`.
    fn problems(text: &str) -> Vec<(usize, Problem)> {
        let e = parse(text).expect_err("the text has problems");
        assert_eq!(e.label, "sites/test/destinations.yaml");
        e.issues
            .into_iter()
            .map(|i| (i.entry.map_or(0, |e| e.index + 1), i.problem))
            .collect()
    }

    fn entry(name: &str) -> Entry {
        Entry::new(name, Category::Room, Point2::new(1.0, 2.0))
    }

    #[test]
    fn the_documented_example_reads_every_key() {
        let f = parse(EXAMPLE).unwrap();
        assert_eq!(f.label, "sites/test/destinations.yaml");
        assert_eq!(
            f.entries,
            vec![
                Entry {
                    id: Some("pharmacy".into()),
                    name: "Pharmacy".into(),
                    category: Category::Office,
                    position: Point2::new(14.4, 24.0),
                    aliases: vec!["chemist".into(), "drug store".into()],
                    approach: Some(Point2::new(14.4, 20.5)),
                    pronunciation: Some("farm a see".into()),
                    description: Some("The counter is on your left.".into()),
                },
                Entry {
                    id: None,
                    name: "Room 104".into(),
                    category: Category::Room,
                    position: Point2::new(3.0, -2.5),
                    aliases: vec![],
                    approach: None,
                    pronunciation: None,
                    description: None,
                },
            ]
        );
        assert_eq!(f.entries[1].id(), "room-104");
        assert_eq!(f.validate().unwrap(), vec![]);
        // The module docs carry the same example.
        let docs = include_str!("file.rs");
        assert!(docs.contains("//!     position: [14.4, 24.0]  # metres"));
    }

    #[test]
    fn nulls_mean_the_default_for_optional_keys() {
        let f = parse(
            "destinations:\n  - {name: Exit, category: exit, position: [0, 0], id: ~, \
             aliases: ~, approach: ~, pronunciation: ~, description: ~}\n",
        )
        .unwrap();
        assert_eq!(
            f.entries,
            vec![Entry::new("Exit", Category::Exit, Point2::origin())]
        );
        // An empty list is a file without destinations (a warning, not an error).
        let f = parse("destinations: []\n").unwrap();
        assert!(f.entries.is_empty());
        assert_eq!(
            f.validate().unwrap(),
            vec![Warning {
                entry: None,
                kind: WarningKind::NoDestinations
            }]
        );
    }

    #[test]
    fn ids_are_derived_from_names() {
        assert_eq!(derive_id("Room 104"), "room-104");
        assert_eq!(derive_id("West restroom"), "west-restroom");
        assert_eq!(derive_id("Men's room"), "mens-room");
        assert_eq!(derive_id("Women’s  room"), "womens-room");
        assert_eq!(derive_id("--Lift / Elevator--"), "lift-elevator");
        assert_eq!(derive_id("Café 2"), "café-2");
        assert_eq!(derive_id("?!"), "");
        for name in ["Room 104", "Men's room", "Café 2", "A_b"] {
            assert!(is_valid_id(&derive_id(name)), "{name}");
        }
        assert!(!is_valid_id("Room-104"));
        assert!(!is_valid_id("room 104"));
        assert!(!is_valid_id(""));
        assert!(is_valid_id("room_104-b"));
    }

    #[test]
    fn yaml_syntax_errors_have_line_and_column() {
        let p = problems("destinations:\n  - name: Exit\n    position: [1, 2\n");
        assert_eq!(p.len(), 1, "{p:?}");
        let (
            0,
            Problem::Syntax {
                line,
                column,
                message,
            },
        ) = &p[0]
        else {
            panic!("{p:?}");
        };
        assert_eq!((*line, *column), (4, 1), "{message}");
        assert!(
            message.contains("did not find expected ',' or ']'"),
            "{message}"
        );
        assert!(!message.starts_with(" at line"), "{message}");
        let shown = parse("a: b: c\n").unwrap_err().to_string();
        assert_eq!(
            shown,
            "1 problem in the destinations file sites/test/destinations.yaml:\n  - YAML syntax \
             error at line 1, column 5: mapping values are not allowed in this context"
        );
        // A key given twice in an entry is a YAML error too.
        let p = problems("destinations:\n  - name: A\n    name: B\n");
        assert!(
            matches!(&p[0], (0, Problem::Syntax { line: 2, message, .. }) if message.contains("duplicate entry with key \"name\"")),
            "{p:?}"
        );
    }

    #[test]
    fn the_layout_of_the_file_is_checked() {
        let p = problems("");
        assert!(
            matches!(&p[..], [(0, Problem::Layout { found })] if found.contains("empty")),
            "{p:?}"
        );
        let p = problems("- name: Exit\n");
        assert!(
            matches!(&p[..], [(0, Problem::Layout { found })] if found == "a list of 1"),
            "{p:?}"
        );
        let p = problems("places: []\n");
        assert_eq!(
            p,
            vec![
                (
                    0,
                    Problem::UnknownKey {
                        key: "places".into(),
                        valid: &FILE_KEYS,
                        suggestion: None
                    }
                ),
                (
                    0,
                    Problem::MissingKey {
                        key: "destinations",
                        hint: "the list of entries: `destinations:` then `  - name: …` lines"
                    }
                )
            ]
        );
        let p = problems("destination: []\n");
        assert!(
            matches!(
                &p[0],
                (
                    0,
                    Problem::UnknownKey {
                        suggestion: Some("destinations"),
                        ..
                    }
                )
            ),
            "{p:?}"
        );
        let p = problems("destinations: Exit\n");
        assert!(
            matches!(&p[..], [(0, Problem::WrongType { key, .. })] if key == "destinations"),
            "{p:?}"
        );
        let p = problems("destinations:\n  - Exit\n");
        assert!(
            matches!(&p[..], [(1, Problem::WrongType { key, found, .. })] if key == "entry" && found == "the text \"Exit\""),
            "{p:?}"
        );
    }

    #[test]
    fn every_problem_of_a_file_is_reported_at_once() {
        let text = "\
destinations:
  - name: Pharmacy
    category: office
    position: [14.4, 24.0]
    alias: [chemist]
  - name: Kitchen
    category: kitchen
    position: [1, 2]
  - category: room
    position: [.nan, 2]
  - name: Lobby
    category: other
  - name: pharmacy
    category: office
    position: [3, 4]
  - id: Room 5
    name: Room 5
    category: room
    position: [3]
  - name: Coffee
    category: other
    position: [5, 5]
    aliases: [kitchen, lobby, tea]
  - name: ''
    category: other
    position: [1, 1]
    aliases: [a, 7]
";
        let p = problems(text);
        let expect = |entry: usize, pred: &dyn Fn(&Problem) -> bool, what: &str| {
            assert!(
                p.iter().any(|(e, pr)| *e == entry && pred(pr)),
                "entry {entry}: {what} not in {p:#?}"
            );
        };
        expect(
            1,
            &|p| {
                matches!(p, Problem::UnknownKey { key, suggestion: Some("aliases"), valid }
                    if key == "alias" && *valid == &ENTRY_KEYS[..])
            },
            "unknown key alias",
        );
        expect(
            2,
            &|p| matches!(p, Problem::UnknownCategory { given, suggestion: None } if given == "kitchen"),
            "unknown category",
        );
        expect(
            3,
            &|p| matches!(p, Problem::MissingKey { key: "name", .. }),
            "missing name",
        );
        expect(
            3,
            &|p| {
                matches!(
                    p,
                    Problem::NotFinite {
                        key: "position",
                        ..
                    }
                )
            },
            "non-finite position",
        );
        expect(
            4,
            &|p| {
                matches!(
                    p,
                    Problem::MissingKey {
                        key: "position",
                        ..
                    }
                )
            },
            "missing position",
        );
        expect(
            5,
            &|p| {
                matches!(p, Problem::DuplicateName { field: Field::Name, text, other, other_field: Field::Name }
                    if text == "pharmacy" && other.index == 0)
            },
            "duplicate name",
        );
        expect(
            6,
            &|p| matches!(p, Problem::BadId { id, suggestion } if id == "Room 5" && suggestion == "room-5"),
            "bad id",
        );
        expect(
            6,
            &|p| matches!(p, Problem::WrongType { key, .. } if key == "position"),
            "short position",
        );
        expect(
            7,
            &|p| {
                matches!(p, Problem::AliasCollides { alias, other, other_field: Field::Name }
                    if alias == "kitchen" && other.index == 1)
            },
            "alias = another's name",
        );
        expect(
            7,
            &|p| {
                matches!(p, Problem::AliasCollides { alias, other, .. }
                    if alias == "lobby" && other.index == 3)
            },
            "alias = another's name (entry with problems of its own)",
        );
        expect(
            8,
            &|p| matches!(p, Problem::EmptyText { key } if key == "name"),
            "empty name",
        );
        expect(
            8,
            &|p| matches!(p, Problem::WrongType { key, .. } if key == "aliases[2]"),
            "alias not a text",
        );
        // Nothing else: the valid alias "tea" and the valid entries raise nothing.
        assert_eq!(p.len(), 12, "{p:#?}");
        let shown = parse(text).unwrap_err().to_string();
        assert!(
            shown.starts_with(
                "12 problems in the destinations file sites/test/destinations.yaml:\n"
            ),
            "{shown}"
        );
        assert!(
            shown.contains(
                "\n  - entry 1 (\"Pharmacy\", id `pharmacy`): unknown key `alias` (did you mean \
                 `aliases`?); the valid keys are: id, name, category, position, aliases, \
                 approach, pronunciation, description"
            ),
            "{shown}"
        );
        assert!(
            shown.contains(
                "\n  - entry 2 (\"Kitchen\", id `kitchen`): unknown category `kitchen`; the \
                 categories are: room, restroom, water_fountain, exit, elevator, stairs, \
                 fire_extinguisher, office, other"
            ),
            "{shown}"
        );
        assert!(
            shown.contains(
                "\n  - entry 5 (\"pharmacy\", id `pharmacy`): its name \"pharmacy\" is already the \
                 name of entry 1 (\"Pharmacy\", id `pharmacy`)"
            ),
            "{shown}"
        );
        assert!(
            shown.contains("\n  - entry 3: `name` is missing"),
            "{shown}"
        );
    }

    #[test]
    fn categories_are_forgiving_about_case_and_separators_and_suggest() {
        let f = parse(
            "destinations:\n  - {name: A, category: Water Fountain, position: [0, 0]}\n  - {name: \
             B, category: FIRE-EXTINGUISHER, position: [0, 0]}\n",
        )
        .unwrap();
        assert_eq!(f.entries[0].category, Category::WaterFountain);
        assert_eq!(f.entries[1].category, Category::FireExtinguisher);
        let p = problems("destinations:\n  - {name: A, category: restrom, position: [0, 0]}\n");
        assert_eq!(
            p,
            vec![(
                1,
                Problem::UnknownCategory {
                    given: "restrom".into(),
                    suggestion: Some("restroom")
                }
            )]
        );
        let p = problems("destinations:\n  - {name: A, category: 3, position: [0, 0]}\n");
        assert!(
            matches!(&p[..], [(1, Problem::WrongType { key, .. })] if key == "category"),
            "{p:?}"
        );
    }

    #[test]
    fn names_are_compared_ignoring_case_spaces_and_punctuation() {
        let p = problems(
            "destinations:\n  - {name: West restroom, category: restroom, position: [0, 0]}\n  - \
             {name: west  Restroom, id: other, category: restroom, position: [0, 0]}\n",
        );
        assert!(
            matches!(&p[..], [(2, Problem::DuplicateName { other, .. })] if other.index == 0),
            "{p:?}"
        );
        // Derived ids that clash are reported once, as names.
        let p = problems(
            "destinations:\n  - {name: Room 104, category: room, position: [0, 0]}\n  - {name: \
             Room-104, category: room, position: [0, 0]}\n",
        );
        assert_eq!(p.len(), 1, "{p:?}");
        assert!(matches!(&p[0], (2, Problem::DuplicateName { .. })), "{p:?}");
        // A written id used twice.
        let p = problems(
            "destinations:\n  - {id: a, name: One, category: room, position: [0, 0]}\n  - {id: \
             a, name: Two, category: room, position: [0, 0]}\n",
        );
        assert!(
            matches!(&p[..], [(2, Problem::DuplicateId { id, other })] if id == "a" && other.index == 0),
            "{p:?}"
        );
        // A written id that is another entry's derived id: a duplicate id, once.
        let p = problems(
            "destinations:\n  - {name: Exit, category: exit, position: [0, 0]}\n  - {id: exit, \
             name: Main door, category: exit, position: [0, 0]}\n",
        );
        assert!(
            matches!(&p[..], [(2, Problem::DuplicateId { id, other })] if id == "exit" && other.index == 0),
            "{p:?}"
        );
        // A written id that is another entry's name (not its id).
        let p = problems(
            "destinations:\n  - {id: door, name: Exit, category: exit, position: [0, 0]}\n  - \
             {id: exit, name: Main door, category: exit, position: [0, 0]}\n",
        );
        assert!(
            matches!(&p[..], [(2, Problem::DuplicateName { field: Field::Id, text, other, other_field: Field::Name })]
                if text == "exit" && other.index == 0),
            "{p:?}"
        );
        // A pronunciation that is another entry's name.
        let p = problems(
            "destinations:\n  - {name: Lab, category: room, position: [0, 0]}\n  - {name: Labb, \
             pronunciation: lab, category: room, position: [0, 0]}\n",
        );
        assert!(
            matches!(
                &p[..],
                [(
                    2,
                    Problem::DuplicateName {
                        field: Field::Pronunciation,
                        ..
                    }
                )]
            ),
            "{p:?}"
        );
    }

    #[test]
    fn aliases_may_be_shared_but_not_be_another_place() {
        // Shared aliases are how "restroom" means either restroom.
        let text = "\
destinations:
  - {name: West restroom, category: restroom, position: [0, 0], aliases: [restroom, toilet]}
  - {name: East restroom, category: restroom, position: [9, 0], aliases: [restroom, Toilet]}
";
        assert_eq!(parse(text).unwrap().validate().unwrap(), vec![]);
        // An alias that is another's id (written) or pronunciation.
        let p = problems(
            "destinations:\n  - {id: r1, name: Lab, pronunciation: the lab, category: room, \
             position: [0, 0]}\n  - {name: Office, aliases: [R1, The Lab], category: office, \
             position: [0, 0]}\n",
        );
        assert_eq!(p.len(), 2, "{p:?}");
        assert!(
            matches!(&p[0], (2, Problem::AliasCollides { alias, other_field: Field::Id, .. }) if alias == "R1"),
            "{p:?}"
        );
        assert!(
            matches!(&p[1], (2, Problem::AliasCollides { alias, other_field: Field::Pronunciation, .. }) if alias == "The Lab"),
            "{p:?}"
        );
        // Its own name, or twice: warnings.
        let f = parse(
            "destinations:\n  - {id: k1, name: Kitchen, aliases: [kitchen, k1, tea, Tea, board room, \
             boardroom], \
             category: other, position: [0, 0]}\n",
        )
        .unwrap();
        let kinds: Vec<WarningKind> = f.validate().unwrap().into_iter().map(|w| w.kind).collect();
        assert_eq!(
            kinds,
            vec![
                WarningKind::AliasIsOwnName {
                    alias: "kitchen".into(),
                    field: Field::Name
                },
                WarningKind::RepeatedAlias {
                    alias: "Tea".into()
                },
            ]
        );
    }

    #[test]
    fn wrong_types_say_what_was_expected() {
        let p = problems(
            "destinations:\n  - {name: 104, category: room, position: '1, 2', aliases: chemist, \
             description: [a]}\n",
        );
        let keys: Vec<String> = p
            .iter()
            .map(|(_, pr)| match pr {
                Problem::WrongType { key, .. } => key.clone(),
                other => panic!("{other:?}"),
            })
            .collect();
        assert_eq!(keys, ["name", "position", "aliases", "description"]);
        let shown = p[0].1.to_string();
        assert_eq!(
            shown,
            "`name` must be a text (put it in quotes if it looks like a number or yes/no); \
             found the number 104"
        );
        assert!(
            p[2].1
                .to_string()
                .contains("e.g. `aliases: [chemist, drug store]`")
        );
        let p = problems("destinations:\n  - {name: A, category: room, position: [1, .inf]}\n");
        assert_eq!(
            p,
            vec![(
                1,
                Problem::NotFinite {
                    key: "position",
                    found: "[1, inf]".into()
                }
            )]
        );
        let p = problems(
            "destinations:\n  - {name: A, category: room, position: [1, 2], approach: [1, 2, 3]}\n",
        );
        assert!(
            matches!(&p[..], [(1, Problem::WrongType { key, .. })] if key == "approach"),
            "{p:?}"
        );
        let p = problems("destinations:\n  - {name: A, category: room, position: [1, 2], 7: x}\n");
        assert!(
            matches!(&p[..], [(1, Problem::UnknownKey { key, .. })] if key == "7"),
            "{p:?}"
        );
    }

    #[test]
    fn validate_checks_entries_made_in_code() {
        let mut f = DestinationsFile::new("console");
        f.entries.push(entry("Lab"));
        let mut bad = entry("lab");
        bad.position.x = f64::NAN;
        bad.aliases.push(" ".into());
        bad.id = Some("Lab!".into());
        f.entries.push(bad);
        let e = f.validate().unwrap_err();
        assert_eq!(e.label, "console");
        let problems: Vec<&Problem> = e.issues.iter().map(|i| &i.problem).collect();
        assert!(
            matches!(
                &problems[..],
                [
                    Problem::NotFinite {
                        key: "position",
                        ..
                    },
                    Problem::EmptyText { .. },
                    Problem::BadId { .. },
                    Problem::DuplicateName { .. }
                ]
            ),
            "{problems:?}"
        );
        assert!(
            e.issues
                .iter()
                .all(|i| i.entry.as_ref().unwrap().index == 1)
        );
    }

    #[test]
    fn the_writer_writes_readable_yaml() {
        let f = parse(EXAMPLE).unwrap();
        let yaml = f.to_yaml();
        assert_eq!(
            yaml,
            "# waymark destinations; the format is described in the docs of \
             waymark_maps::destination::file
destinations:
  - id: pharmacy
    name: Pharmacy
    category: office
    position: [14.4, 24.0]
    aliases: [chemist, drug store]
    approach: [14.4, 20.5]
    pronunciation: farm a see
    description: The counter is on your left.
  - name: Room 104
    category: room
    position: [3.0, -2.5]
"
        );
        assert_eq!(parse(&yaml).unwrap(), f);
        assert_eq!(
            DestinationsFile::new("x").to_yaml().lines().last(),
            Some("destinations: []")
        );
    }

    #[test]
    fn awkward_texts_are_quoted() {
        for (text, quoted) in [
            ("yes", true),
            ("No", true),
            ("null", true),
            ("Room: 5", true),
            ("a, b", true),
            ("[x]", true),
            ("#1", true),
            ("7 up", true),
            ("x ", true),
            (" x", true),
            ("say \"hi\"", true),
            ("men's room", false),
            ("Dr. Win (office)", false),
            ("Café", false),
        ] {
            let y = yaml_text(text);
            assert_eq!(y.starts_with('"'), quoted, "{text:?} → {y}");
        }
    }

    #[test]
    fn entries_and_destinations_convert() {
        let mut d = Destination::named(
            "room-104",
            "Room 104",
            &["one oh four"],
            Category::Room,
            Point2::new(1.0, 2.0),
        );
        d.nearest_marker = Some(3);
        let e = Entry::from_destination(&d);
        assert_eq!(e.id, None, "the derived id is not written");
        d.id = "r104".into();
        let e = Entry::from_destination(&d);
        assert_eq!(e.id.as_deref(), Some("r104"));
        assert_eq!(e.to_destination().approach, None);
        let back = e.destination_at(Point2::new(1.0, 1.5));
        assert_eq!(back.id, "r104");
        assert_eq!(back.approach, Some(Point2::new(1.0, 1.5)));
        assert_eq!(back.nearest_marker, None);
        let f = DestinationsFile::from_destinations("bundle", &[d]);
        assert_eq!(parse(&f.to_yaml()).unwrap().entries, f.entries);
    }

    #[test]
    fn suggestions_are_typos_only() {
        assert_eq!(closest("alias", &ENTRY_KEYS), Some("aliases"));
        assert_eq!(closest("Positon", &ENTRY_KEYS), Some("position"));
        assert_eq!(closest("descripton", &ENTRY_KEYS), Some("description"));
        assert_eq!(closest("colour", &ENTRY_KEYS), None);
        assert_eq!(closest("x", &ENTRY_KEYS), None);
        assert_eq!(edit_distance("kitten", "sitting"), 3);
        assert_eq!(edit_distance("", "ab"), 2);
    }

    /// Texts with every kind of character a writer must take care of.
    fn text() -> impl Strategy<Value = String> {
        prop_oneof![
            "[a-zA-Z][a-zA-Z0-9 '._()-]{0,12}",
            "\\PC{0,10}",
            prop::sample::select(vec![
                "yes",
                "No",
                "~",
                "null",
                "1.5",
                "-3",
                "a: b",
                "x #y",
                "[a]",
                "{b}",
                "'q'",
                "\"d\"",
                "\\",
                "tab\there",
                "line\nbreak",
                "\u{2028}",
                "\u{feff}x",
                "é",
            ])
            .prop_map(str::to_owned),
        ]
    }

    fn number() -> impl Strategy<Value = f64> {
        prop_oneof![
            -1000.0..1000.0f64,
            prop::num::f64::NORMAL | prop::num::f64::SUBNORMAL | prop::num::f64::ZERO,
            Just(1e-7),
            Just(1e20),
        ]
    }

    fn file() -> impl Strategy<Value = DestinationsFile> {
        let one = (
            prop::option::of(Just(())),
            text(),
            prop::sample::select(Category::ALL.to_vec()),
            (number(), number()),
            prop::collection::vec(text(), 0..3),
            prop::option::of((number(), number())),
            prop::option::of(text()),
            prop::option::of(text()),
        );
        prop::collection::vec(one, 0..5).prop_map(|list| {
            let entries = list
                .into_iter()
                .enumerate()
                .map(|(i, (id, name, category, p, aliases, a, pron, desc))| {
                    // Prefixes keep names apart whatever the random text is.
                    Entry {
                        id: id.map(|_| format!("id-{i}")),
                        name: format!("n{i}q {name}"),
                        category,
                        position: Point2::new(p.0, p.1),
                        aliases: aliases
                            .into_iter()
                            .enumerate()
                            .map(|(j, a)| format!("a{i}q{j}q {a}"))
                            .collect(),
                        approach: a.map(|a| Point2::new(a.0, a.1)),
                        pronunciation: pron.map(|p| format!("p{i}q {p}")),
                        description: desc.map(|d| format!("d {d}")),
                    }
                })
                .collect();
            DestinationsFile {
                label: "round trip".into(),
                entries,
            }
        })
    }

    proptest! {
        #[test]
        fn written_files_read_back_the_same(f in file()) {
            let yaml = f.to_yaml();
            let back = DestinationsFile::parse(&yaml, "round trip");
            prop_assert_eq!(back.as_ref().map(|b| &b.entries), Ok(&f.entries), "{}", yaml);
        }

        #[test]
        fn arbitrary_text_never_panics(s in "\\PC{0,200}") {
            let _ = DestinationsFile::parse(&s, "fuzz");
        }
    }
}
