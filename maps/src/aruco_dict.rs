//! The real bit patterns of OpenCV's 4×4 ArUco dictionaries, for printing marker faces.
//!
//! `DICT_4X4_50`, `DICT_4X4_100`, `DICT_4X4_250` and `DICT_4X4_1000` share one table: in
//! OpenCV the smaller dictionaries are the first 50, 100 and 250 entries of
//! `DICT_4X4_1000` (the generator, `scripts/gen_aruco_dict.py`, verifies that). The table
//! (`maps/src/aruco_dict/data.rs`) was generated once from OpenCV; its header names the
//! OpenCV version and says how to regenerate it.
//!
//! A printed marker is 6 × 6 modules: a one-module black border around the 4 × 4 data
//! bits. [`marker_bits`] gives the data bits, `true` for a white module, row 0 at the top
//! as printed (the orientation OpenCV's `generateImageMarker` draws).

mod data;

/// The 4×4 dictionaries waymark knows, smallest first, with their sizes.
pub const DICTIONARIES: [(&str, u32); 4] = [
    ("DICT_4X4_50", 50),
    ("DICT_4X4_100", 100),
    ("DICT_4X4_250", 250),
    ("DICT_4X4_1000", 1000),
];

/// Number of ids in a dictionary (`DICT_4X4_50` → 50), `None` for a dictionary this table
/// does not hold.
pub fn dictionary_size(name: &str) -> Option<u32> {
    DICTIONARIES
        .iter()
        .find(|(n, _)| *n == name)
        .map(|&(_, size)| size)
}

/// The smallest known dictionary with at least `ids` ids, `None` beyond 1000.
pub fn smallest_dictionary_for(ids: usize) -> Option<&'static str> {
    DICTIONARIES
        .iter()
        .find(|&&(_, size)| ids <= size as usize)
        .map(|&(name, _)| name)
}

/// The 4×4 data bits of marker `id` of `dictionary` (row 0 at the top, `true` = white),
/// `None` for an unknown dictionary or an id outside it.
pub fn marker_bits(dictionary: &str, id: u32) -> Option<[[bool; 4]; 4]> {
    if id >= dictionary_size(dictionary)? {
        return None;
    }
    let word = *data::DICT_4X4_1000.get(id as usize)?;
    let mut bits = [[false; 4]; 4];
    for (r, row) in bits.iter_mut().enumerate() {
        for (c, bit) in row.iter_mut().enumerate() {
            *bit = word >> (15 - (r * 4 + c)) & 1 == 1;
        }
    }
    Some(bits)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;

    /// Parses rows like `"1011"` (printed by OpenCV, 1 = white).
    fn pattern(rows: [&str; 4]) -> [[bool; 4]; 4] {
        let mut out = [[false; 4]; 4];
        for (r, row) in rows.iter().enumerate() {
            for (c, ch) in row.chars().enumerate() {
                out[r][c] = ch == '1';
            }
        }
        out
    }

    #[test]
    fn known_patterns_from_opencv() {
        // Printed with `cv2.aruco.generateImageMarker(dict, id, 6)[1:5, 1:5] > 127`.
        let cases = [
            ("DICT_4X4_50", 0, ["1011", "0101", "0011", "0010"]),
            ("DICT_4X4_50", 1, ["0000", "1111", "1001", "1010"]),
            ("DICT_4X4_50", 49, ["0101", "0000", "0001", "0011"]),
            ("DICT_4X4_250", 200, ["0101", "1000", "0001", "0110"]),
            ("DICT_4X4_1000", 999, ["1111", "0111", "1011", "1111"]),
        ];
        for (dict, id, rows) in cases {
            assert_eq!(marker_bits(dict, id), Some(pattern(rows)), "{dict} {id}");
        }
    }

    #[test]
    fn sizes_and_bounds() {
        assert_eq!(dictionary_size("DICT_4X4_50"), Some(50));
        assert_eq!(dictionary_size("DICT_4X4_1000"), Some(1000));
        assert_eq!(dictionary_size("DICT_5X5_50"), None);
        assert!(marker_bits("DICT_4X4_50", 49).is_some());
        assert!(marker_bits("DICT_4X4_50", 50).is_none());
        assert!(marker_bits("DICT_4X4_1000", 1000).is_none());
        assert!(marker_bits("DICT_6X6_250", 0).is_none());
        assert_eq!(smallest_dictionary_for(0), Some("DICT_4X4_50"));
        assert_eq!(smallest_dictionary_for(50), Some("DICT_4X4_50"));
        assert_eq!(smallest_dictionary_for(51), Some("DICT_4X4_100"));
        assert_eq!(smallest_dictionary_for(251), Some("DICT_4X4_1000"));
        assert_eq!(smallest_dictionary_for(1001), None);
        // The smaller dictionaries are prefixes of the big one.
        assert_eq!(
            marker_bits("DICT_4X4_50", 7),
            marker_bits("DICT_4X4_1000", 7)
        );
    }

    fn rotate(b: [[bool; 4]; 4]) -> [[bool; 4]; 4] {
        let mut out = [[false; 4]; 4];
        for (r, row) in out.iter_mut().enumerate() {
            for (c, bit) in row.iter_mut().enumerate() {
                *bit = b[3 - c][r];
            }
        }
        out
    }

    #[test]
    fn ids_are_distinct_under_rotation() {
        for (dict, size) in DICTIONARIES {
            let mut seen = HashSet::new();
            for id in 0..size {
                let Some(mut b) = marker_bits(dict, id) else {
                    panic!("{dict} {id} missing");
                };
                for _ in 0..4 {
                    assert!(seen.insert(b), "{dict}: id {id} repeats a pattern");
                    b = rotate(b);
                }
            }
            assert_eq!(seen.len(), 4 * size as usize);
        }
    }
}
