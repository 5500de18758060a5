//! Destinations: the named places a wearer can ask for.
//!
//! [`Destination`] is how a place travels in the bundle. An operator describes the places
//! of a real map in a destinations file ([`mod@file`]: YAML, written by hand or by the
//! console), and [`snap`] checks it against the map and gives every place an approach
//! point the planner can route to.

use nalgebra::Point2;
use serde::{Deserialize, Serialize};

pub mod file;
pub mod snap;

pub use file::{
    DestinationsError, DestinationsFile, Entry, EntryRef, Issue, Problem, Warning, WarningKind,
};
pub use snap::{Resolved, Site, SnapConfig, resolve_text};

/// What kind of place a destination is. "Nearest restroom" asks by category.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Category {
    /// A numbered or named room.
    Room,
    /// A restroom (toilet).
    Restroom,
    /// A water fountain.
    WaterFountain,
    /// A building exit.
    Exit,
    /// An elevator.
    Elevator,
    /// A staircase.
    Stairs,
    /// A fire extinguisher.
    FireExtinguisher,
    /// An office, desk or counter.
    Office,
    /// Anything else.
    Other,
}

impl Category {
    /// Every category, in a stable order.
    pub const ALL: [Category; 9] = [
        Category::Room,
        Category::Restroom,
        Category::WaterFountain,
        Category::Exit,
        Category::Elevator,
        Category::Stairs,
        Category::FireExtinguisher,
        Category::Office,
        Category::Other,
    ];

    /// The name of the category as files and the bundle write it (`water_fountain`).
    pub fn as_str(self) -> &'static str {
        match self {
            Category::Room => "room",
            Category::Restroom => "restroom",
            Category::WaterFountain => "water_fountain",
            Category::Exit => "exit",
            Category::Elevator => "elevator",
            Category::Stairs => "stairs",
            Category::FireExtinguisher => "fire_extinguisher",
            Category::Office => "office",
            Category::Other => "other",
        }
    }

    /// The category named `name`: [`Category::as_str`], ignoring case, with spaces or
    /// hyphens accepted for the underscore (`Water fountain`, `water-fountain`).
    pub fn from_name(name: &str) -> Option<Category> {
        let wanted: String = name
            .trim()
            .chars()
            .map(|c| match c {
                ' ' | '-' => '_',
                c => c.to_ascii_lowercase(),
            })
            .collect();
        Category::ALL.into_iter().find(|c| c.as_str() == wanted)
    }
}

impl std::fmt::Display for Category {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A named place in the map.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Destination {
    /// Stable identifier, unique in a bundle (e.g. `room-104`).
    pub id: String,
    /// Display name, e.g. `Room 104`.
    pub name: String,
    /// Other names people use, e.g. `toilet`, `bathroom`.
    #[serde(default)]
    pub aliases: Vec<String>,
    /// What kind of place it is.
    pub category: Category,
    /// Where the place itself is (a door, a fountain on the wall), world metres.
    pub position: Point2<f64>,
    /// Where the wearer should stand to have arrived (a free cell in front of the place).
    /// `None`: the nearest free point to `position` is used.
    #[serde(default)]
    pub approach: Option<Point2<f64>>,
    /// How to pronounce the name when it differs from the spelling.
    #[serde(default)]
    pub pronunciation: Option<String>,
    /// A short description spoken on arrival for first-time users.
    #[serde(default)]
    pub description: Option<String>,
    /// The cuboid id of the nearest marker, filled by marker association.
    #[serde(default)]
    pub nearest_marker: Option<u32>,
}

impl Destination {
    /// A place with a name, aliases and a category at `position`, and nothing else
    /// (no approach point, pronunciation, description or marker): for tests and tools.
    pub fn named(
        id: &str,
        name: &str,
        aliases: &[&str],
        category: Category,
        position: Point2<f64>,
    ) -> Self {
        Self {
            id: id.to_owned(),
            name: name.to_owned(),
            aliases: aliases.iter().map(|a| (*a).to_owned()).collect(),
            category,
            position,
            approach: None,
            pronunciation: None,
            description: None,
            nearest_marker: None,
        }
    }

    /// The point a route to this destination should end at.
    pub fn goal(&self) -> Point2<f64> {
        self.approach.unwrap_or(self.position)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn category_names_match_the_bundle_serialisation() {
        for c in Category::ALL {
            let json = serde_json::to_string(&c).unwrap();
            assert_eq!(json, format!("\"{}\"", c.as_str()));
            assert_eq!(Category::from_name(c.as_str()), Some(c));
            assert_eq!(c.to_string(), c.as_str());
        }
        assert_eq!(
            Category::from_name(" Water fountain"),
            Some(Category::WaterFountain)
        );
        assert_eq!(
            Category::from_name("FIRE-extinguisher"),
            Some(Category::FireExtinguisher)
        );
        assert_eq!(Category::from_name("lift"), None);
        assert_eq!(Category::from_name(""), None);
    }
}
