//! ArUco dictionary names, as OpenCV spells them.
//!
//! `DICT_4X4_50`, `4x4_50`, `dict_aruco_original` and `APRILTAG_36h11` all parse: the
//! `DICT_` prefix is optional and case does not matter.

use std::fmt;
use std::str::FromStr;

use opencv::aruco::PREDEFINED_DICTIONARY_NAME as Cv;

use super::VisionError;

/// One of OpenCV 4.6's predefined ArUco dictionaries.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
#[non_exhaustive]
#[allow(missing_docs)] // the names say it: markers of N×N bits, M markers
pub enum Dictionary {
    #[default]
    Dict4x4_50,
    Dict4x4_100,
    Dict4x4_250,
    Dict4x4_1000,
    Dict5x5_50,
    Dict5x5_100,
    Dict5x5_250,
    Dict5x5_1000,
    Dict6x6_50,
    Dict6x6_100,
    Dict6x6_250,
    Dict6x6_1000,
    Dict7x7_50,
    Dict7x7_100,
    Dict7x7_250,
    Dict7x7_1000,
    /// The original ArUco library's 1024 markers of 5×5 bits.
    ArucoOriginal,
    AprilTag16h5,
    AprilTag25h9,
    AprilTag36h10,
    AprilTag36h11,
}

/// Every dictionary with its OpenCV name and constant, in OpenCV's order.
const TABLE: [(Dictionary, &str, Cv); 21] = [
    (Dictionary::Dict4x4_50, "DICT_4X4_50", Cv::DICT_4X4_50),
    (Dictionary::Dict4x4_100, "DICT_4X4_100", Cv::DICT_4X4_100),
    (Dictionary::Dict4x4_250, "DICT_4X4_250", Cv::DICT_4X4_250),
    (Dictionary::Dict4x4_1000, "DICT_4X4_1000", Cv::DICT_4X4_1000),
    (Dictionary::Dict5x5_50, "DICT_5X5_50", Cv::DICT_5X5_50),
    (Dictionary::Dict5x5_100, "DICT_5X5_100", Cv::DICT_5X5_100),
    (Dictionary::Dict5x5_250, "DICT_5X5_250", Cv::DICT_5X5_250),
    (Dictionary::Dict5x5_1000, "DICT_5X5_1000", Cv::DICT_5X5_1000),
    (Dictionary::Dict6x6_50, "DICT_6X6_50", Cv::DICT_6X6_50),
    (Dictionary::Dict6x6_100, "DICT_6X6_100", Cv::DICT_6X6_100),
    (Dictionary::Dict6x6_250, "DICT_6X6_250", Cv::DICT_6X6_250),
    (Dictionary::Dict6x6_1000, "DICT_6X6_1000", Cv::DICT_6X6_1000),
    (Dictionary::Dict7x7_50, "DICT_7X7_50", Cv::DICT_7X7_50),
    (Dictionary::Dict7x7_100, "DICT_7X7_100", Cv::DICT_7X7_100),
    (Dictionary::Dict7x7_250, "DICT_7X7_250", Cv::DICT_7X7_250),
    (Dictionary::Dict7x7_1000, "DICT_7X7_1000", Cv::DICT_7X7_1000),
    (
        Dictionary::ArucoOriginal,
        "DICT_ARUCO_ORIGINAL",
        Cv::DICT_ARUCO_ORIGINAL,
    ),
    (
        Dictionary::AprilTag16h5,
        "DICT_APRILTAG_16h5",
        Cv::DICT_APRILTAG_16h5,
    ),
    (
        Dictionary::AprilTag25h9,
        "DICT_APRILTAG_25h9",
        Cv::DICT_APRILTAG_25h9,
    ),
    (
        Dictionary::AprilTag36h10,
        "DICT_APRILTAG_36h10",
        Cv::DICT_APRILTAG_36h10,
    ),
    (
        Dictionary::AprilTag36h11,
        "DICT_APRILTAG_36h11",
        Cv::DICT_APRILTAG_36h11,
    ),
];

impl Dictionary {
    /// Every dictionary, in OpenCV's order.
    pub fn all() -> impl Iterator<Item = Dictionary> {
        TABLE.iter().map(|(d, _, _)| *d)
    }

    /// OpenCV's name, with the `DICT_` prefix (`"DICT_4X4_50"`).
    pub fn name(self) -> &'static str {
        TABLE
            .iter()
            .find(|(d, _, _)| *d == self)
            .map_or("DICT_4X4_50", |(_, n, _)| n)
    }

    /// The OpenCV constant.
    pub fn to_opencv(self) -> Cv {
        TABLE
            .iter()
            .find(|(d, _, _)| *d == self)
            .map_or(Cv::DICT_4X4_50, |(_, _, c)| *c)
    }

    /// Loads OpenCV's dictionary.
    pub fn load(self) -> Result<opencv::core::Ptr<opencv::aruco::Dictionary>, VisionError> {
        opencv::aruco::get_predefined_dictionary(self.to_opencv())
            .map_err(super::cv("loading the ArUco dictionary"))
    }
}

impl fmt::Display for Dictionary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Dictionary {
    type Err = VisionError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let wanted = s.trim().to_ascii_uppercase();
        let wanted = wanted.strip_prefix("DICT_").unwrap_or(&wanted);
        TABLE
            .iter()
            .find(|(_, n, _)| n.to_ascii_uppercase().strip_prefix("DICT_") == Some(wanted))
            .map(|(d, _, _)| *d)
            .ok_or_else(|| VisionError::UnknownDictionary {
                name: s.to_owned(),
                valid: TABLE
                    .iter()
                    .map(|(_, n, _)| *n)
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_with_or_without_prefix_in_any_case() {
        assert_eq!(
            "DICT_4X4_50".parse::<Dictionary>().unwrap(),
            Dictionary::Dict4x4_50
        );
        assert_eq!(
            "4x4_50".parse::<Dictionary>().unwrap(),
            Dictionary::Dict4x4_50
        );
        assert_eq!(
            "dict_aruco_original".parse::<Dictionary>().unwrap(),
            Dictionary::ArucoOriginal
        );
        assert_eq!(
            "DICT_APRILTAG_36h11".parse::<Dictionary>().unwrap(),
            Dictionary::AprilTag36h11
        );
        assert_eq!(
            "apriltag_16H5".parse::<Dictionary>().unwrap(),
            Dictionary::AprilTag16h5
        );
        for d in Dictionary::all() {
            assert_eq!(d.name().parse::<Dictionary>().unwrap(), d);
            assert!(d.load().is_ok(), "{d}");
        }
    }

    #[test]
    fn unknown_name_lists_the_valid_ones() {
        let err = "4x4_51".parse::<Dictionary>().unwrap_err().to_string();
        assert!(err.contains("4x4_51"), "{err}");
        assert!(err.contains("DICT_4X4_50"), "{err}");
        assert!(err.contains("DICT_APRILTAG_36h11"), "{err}");
    }
}
