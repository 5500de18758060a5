//! What the installer prints: the marker faces as true-size SVG, and the placement sheet
//! (where each cuboid goes, which way its faces look).
//!
//! A face is drawn in millimetres: the marker of side `side_mm` is 6 × 6 modules (4 × 4
//! data bits inside a one-module black border), surrounded by a white quiet zone of one
//! module, with a dashed cut line around the quiet zone and the id and label printed
//! under it. Black modules are drawn one `<rect>` each. The SVG's `width` and `height`
//! are in `mm`, so any printer at 100 % scale prints the marker at true size.

use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

use crate::aruco_dict::marker_bits;
use crate::destination::Destination;
use crate::markers::MarkerDb;

/// Height of the label strip under a face, millimetres.
const LABEL_MM: f64 = 8.0;
/// Font size of the label, millimetres.
const FONT_MM: f64 = 3.5;

/// A paper size.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Page {
    /// ISO A4 portrait, 210 × 297 mm.
    A4,
    /// US Letter portrait, 215.9 × 279.4 mm.
    Letter,
    /// ISO A3 portrait, 297 × 420 mm: holds one 20 cm face with its quiet zone.
    A3,
}

impl Page {
    /// Width and height, millimetres.
    pub fn size_mm(self) -> (f64, f64) {
        match self {
            Page::A4 => (210.0, 297.0),
            Page::Letter => (215.9, 279.4),
            Page::A3 => (297.0, 420.0),
        }
    }

    /// The smallest ISO page (A4, then A3) on which a face of side `side_mm` fits at true
    /// size with its quiet zone and label; `None` when not even A3 holds it.
    pub fn smallest_iso_for(side_mm: f64) -> Option<Page> {
        let (fw, fh) = face_box_mm(side_mm);
        [Page::A4, Page::A3].into_iter().find(|p| {
            let (w, h) = p.size_mm();
            let m = p.margin_mm();
            fw <= w - 2.0 * m && fh <= h - 2.0 * m
        })
    }

    /// The unprinted margin kept on every side, millimetres.
    pub fn margin_mm(self) -> f64 {
        10.0
    }
}

/// Why a sheet of faces could not be laid out.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PrintError {
    /// The dictionary is not one waymark knows, or the id is outside it.
    #[error("ArUco id {id} is not in dictionary {dictionary}")]
    UnknownMarker {
        /// The dictionary asked for.
        dictionary: String,
        /// The id asked for.
        id: u32,
    },
    /// One face with its quiet zone and label does not fit on the page.
    #[error(
        "a {side_mm} mm marker needs {needed_mm:.1} mm with its quiet zone and label, more than the page's printable {available_mm:.1} mm"
    )]
    TooLarge {
        /// The marker side asked for, millimetres.
        side_mm: f64,
        /// Room one face needs (its larger side), millimetres.
        needed_mm: f64,
        /// Room the page offers (its smaller printable side), millimetres.
        available_mm: f64,
    },
    /// The marker side is not a positive finite length.
    #[error("marker side {0} mm is not a positive length")]
    BadSide(f64),
}

/// Escapes text for SVG/XML content.
fn xml_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for ch in s.chars() {
        match ch {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

/// Size `(width, height)` of one face's drawing with quiet zone and label, millimetres.
fn face_box_mm(side_mm: f64) -> (f64, f64) {
    let module = side_mm / 6.0;
    (8.0 * module, 8.0 * module + LABEL_MM)
}

/// Draws one face (quiet zone, marker, cut line, label) with its top-left at `(x, y)`.
fn draw_face(out: &mut String, bits: &[[bool; 4]; 4], x: f64, y: f64, side_mm: f64, text: &str) {
    let module = side_mm / 6.0;
    let (w, h) = face_box_mm(side_mm);
    let _ = writeln!(
        out,
        r##"<rect class="q" x="{x:.3}" y="{y:.3}" width="{w:.3}" height="{q:.3}" fill="#fff"/>"##,
        q = 8.0 * module
    );
    let _ = writeln!(
        out,
        r##"<rect class="cut" x="{x:.3}" y="{y:.3}" width="{w:.3}" height="{h:.3}" fill="none" stroke="#999" stroke-width="0.2" stroke-dasharray="1 1"/>"##
    );
    for r in 0..6 {
        for c in 0..6 {
            let border = r == 0 || c == 0 || r == 5 || c == 5;
            let black = border || !bits[r - 1][c - 1];
            if black {
                let _ = writeln!(
                    out,
                    r##"<rect class="m" x="{:.3}" y="{:.3}" width="{module:.3}" height="{module:.3}" fill="#000"/>"##,
                    x + (c as f64 + 1.0) * module,
                    y + (r as f64 + 1.0) * module,
                );
            }
        }
    }
    let _ = writeln!(
        out,
        r##"<text x="{:.3}" y="{:.3}" font-family="sans-serif" font-size="{FONT_MM}" text-anchor="middle" fill="#000">{}</text>"##,
        x + w / 2.0,
        y + 8.0 * module + LABEL_MM / 2.0 + FONT_MM / 3.0,
        xml_escape(text),
    );
}

fn svg_open(out: &mut String, w: f64, h: f64) {
    let _ = writeln!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w:.3}mm" height="{h:.3}mm" viewBox="0 0 {w:.3} {h:.3}" shape-rendering="crispEdges">"#
    );
}

fn face_text(dictionary: &str, aruco_id: u32, label: &str) -> String {
    if label.is_empty() {
        format!("{dictionary} #{aruco_id}")
    } else {
        format!("{dictionary} #{aruco_id} · {label}")
    }
}

/// One printable face at true size (see the module docs): marker `aruco_id` of
/// `dictionary` with black-square side `side_mm`, and `label` (e.g. `cuboid 3, face 90°`)
/// printed under it with the id. `None` for an unknown marker or a side that is not a
/// positive length.
pub fn face_svg(dictionary: &str, aruco_id: u32, side_mm: f64, label: &str) -> Option<String> {
    let bits = marker_bits(dictionary, aruco_id)?;
    if !(side_mm.is_finite() && side_mm > 0.0) {
        return None;
    }
    let (w, h) = face_box_mm(side_mm);
    let mut out = String::new();
    svg_open(&mut out, w, h);
    draw_face(
        &mut out,
        &bits,
        0.0,
        0.0,
        side_mm,
        &face_text(dictionary, aruco_id, label),
    );
    out.push_str("</svg>\n");
    Some(out)
}

/// Pages of faces at true size: `faces` are `(ArUco id, label)`, laid out in rows on
/// `page`, as many per page as fit with 5 mm between them. One SVG document per page.
pub fn sheet_svg(
    dictionary: &str,
    faces: &[(u32, String)],
    side_mm: f64,
    page: Page,
) -> Result<Vec<String>, PrintError> {
    if !(side_mm.is_finite() && side_mm > 0.0) {
        return Err(PrintError::BadSide(side_mm));
    }
    let gap = 5.0;
    let (pw, ph) = page.size_mm();
    let margin = page.margin_mm();
    let (aw, ah) = (pw - 2.0 * margin, ph - 2.0 * margin);
    let (fw, fh) = face_box_mm(side_mm);
    if fw > aw || fh > ah {
        return Err(PrintError::TooLarge {
            side_mm,
            needed_mm: fw.max(fh),
            available_mm: aw.min(ah),
        });
    }
    let cols = (((aw + gap) / (fw + gap)).floor() as usize).max(1);
    let rows = (((ah + gap) / (fh + gap)).floor() as usize).max(1);
    let per_page = cols * rows;
    let mut pages = Vec::new();
    for chunk in faces.chunks(per_page) {
        let mut out = String::new();
        svg_open(&mut out, pw, ph);
        for (i, (id, label)) in chunk.iter().enumerate() {
            let bits = marker_bits(dictionary, *id).ok_or_else(|| PrintError::UnknownMarker {
                dictionary: dictionary.to_owned(),
                id: *id,
            })?;
            let x = margin + (i % cols) as f64 * (fw + gap);
            let y = margin + (i / cols) as f64 * (fh + gap);
            draw_face(
                &mut out,
                &bits,
                x,
                y,
                side_mm,
                &face_text(dictionary, *id, label),
            );
        }
        out.push_str("</svg>\n");
        pages.push(out);
    }
    Ok(pages)
}

/// Every face of a marker database as `(ArUco id, label)` for [`sheet_svg`], labelled
/// `cuboid <id> · <yaw>°` (the face normal's world yaw, degrees).
pub fn face_labels(db: &MarkerDb) -> Vec<(u32, String)> {
    db.cuboids
        .iter()
        .flat_map(|c| {
            c.faces.iter().map(move |f| {
                (
                    f.aruco_id,
                    format!("cuboid {} · {:.0}°", c.id, f.normal_yaw_rad.to_degrees()),
                )
            })
        })
        .collect()
}

/// One cuboid on the placement sheet.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SheetRow {
    /// Cuboid id.
    pub cuboid: u32,
    /// Its faces: `(ArUco id, world yaw of the face normal in degrees, (-180, 180])`,
    /// by increasing yaw.
    pub faces: Vec<(u32, f64)>,
    /// Floor position, metres (map frame).
    pub x_m: f64,
    /// Floor position, metres (map frame).
    pub y_m: f64,
    /// Height of the face centres above the floor, metres.
    pub height_m: f64,
    /// The cuboid's rotation about the vertical, degrees in `[0, 90)`: the smallest
    /// face yaw modulo 90° (0 = faces square to the map axes).
    pub orientation_deg: f64,
    /// Name of the nearest destination, to help the installer find the spot.
    pub nearest_destination: Option<String>,
}

/// Where every cuboid goes: the installer's sheet.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PlacementSheet {
    /// One row per cuboid, in cuboid order.
    pub rows: Vec<SheetRow>,
}

impl PlacementSheet {
    /// The sheet of a marker database; `destinations` name the nearest place to each
    /// cuboid (floor distance to the destination's position).
    pub fn new(db: &MarkerDb, destinations: &[Destination]) -> Self {
        let rows = db
            .cuboids
            .iter()
            .map(|c| {
                let at = c.floor_position();
                let nearest_destination = destinations
                    .iter()
                    .filter(|d| d.position.x.is_finite() && d.position.y.is_finite())
                    .min_by(|a, b| {
                        (a.position - at)
                            .norm()
                            .total_cmp(&(b.position - at).norm())
                    })
                    .map(|d| d.name.clone());
                let orientation_deg = c
                    .faces
                    .iter()
                    .map(|f| f.normal_yaw_rad.to_degrees().rem_euclid(90.0))
                    .map(|d| {
                        if d.abs() < 1e-9 || d > 90.0 - 1e-9 {
                            0.0
                        } else {
                            d
                        }
                    })
                    .min_by(f64::total_cmp)
                    .unwrap_or(0.0);
                SheetRow {
                    cuboid: c.id,
                    faces: c
                        .faces
                        .iter()
                        .map(|f| (f.aruco_id, f.normal_yaw_rad.to_degrees()))
                        .collect(),
                    x_m: at.x,
                    y_m: at.y,
                    height_m: c.position.z,
                    orientation_deg,
                    nearest_destination,
                }
            })
            .collect();
        Self { rows }
    }

    /// The sheet as CSV (RFC 4180): a header row, then one row per cuboid; faces as
    /// `id@deg;id@deg`, lengths in metres to the millimetre, angles to 0.1°.
    pub fn to_csv(&self) -> String {
        let mut out =
            String::from("cuboid,x_m,y_m,height_m,orientation_deg,faces,nearest_destination\r\n");
        for r in &self.rows {
            let faces: Vec<String> = r
                .faces
                .iter()
                .map(|(id, deg)| format!("{id}@{deg:.1}"))
                .collect();
            let _ = write!(
                out,
                "{},{:.3},{:.3},{:.3},{:.1},{},{}\r\n",
                r.cuboid,
                r.x_m,
                r.y_m,
                r.height_m,
                r.orientation_deg,
                faces.join(";"),
                csv_field(r.nearest_destination.as_deref().unwrap_or("")),
            );
        }
        out
    }

    /// The sheet as pretty JSON.
    pub fn to_json(&self) -> Result<String, serde_json::Error> {
        serde_json::to_string_pretty(self)
    }
}

/// A CSV field, quoted when it holds a comma, quote or line break.
fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_owned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::destination::Category;
    use crate::markers::{Cuboid, Face};
    use nalgebra::{Point2, Point3};

    #[test]
    fn face_has_the_right_black_modules_at_true_size() {
        // DICT_4X4_50 id 0: rows 1011 0101 0011 0010 → 8 black data modules + 20 border.
        let svg = face_svg("DICT_4X4_50", 0, 60.0, "cuboid 0 · 0°").unwrap_or_default();
        assert_eq!(svg.matches(r#"class="m""#).count(), 28);
        // 60 mm marker: 10 mm modules, 80 mm with the quiet zone, plus the label strip.
        assert!(
            svg.contains(r#"width="80.000mm" height="88.000mm""#),
            "{svg}"
        );
        assert!(svg.contains(r#"x="10.000" y="10.000" width="10.000""#));
        // Module (row 1, col 2) of the data is black (bit 0 of "1011"): at 30, 20 mm.
        assert!(svg.contains(r#"x="30.000" y="20.000""#));
        // …and (row 1, col 1) is white: no module at 20, 20 mm.
        assert!(!svg.contains(r#"x="20.000" y="20.000""#));
        assert!(svg.contains("DICT_4X4_50 #0 · cuboid 0 · 0°"));
        // id 49: rows 0101 0000 0001 0011 → 11 black.
        let svg = face_svg("DICT_4X4_50", 49, 60.0, "").unwrap_or_default();
        assert_eq!(svg.matches(r#"class="m""#).count(), 31);
        assert!(face_svg("DICT_4X4_50", 50, 60.0, "").is_none());
        assert!(face_svg("DICT_4X4_50", 0, 0.0, "").is_none());
        let svg = face_svg("DICT_4X4_50", 0, 60.0, "<a & b>").unwrap_or_default();
        assert!(svg.contains("&lt;a &amp; b&gt;"));
    }

    #[test]
    fn sheet_lays_faces_on_a4_pages() {
        let faces: Vec<(u32, String)> = (0..10).map(|i| (i, format!("face {i}"))).collect();
        // 45 mm markers: 60 × 68 mm per face; 190 × 277 printable: 3 × 3 per page.
        // A 20 cm face needs A3; a 10 cm face fits on A4.
        assert_eq!(Page::smallest_iso_for(200.0), Some(Page::A3));
        assert_eq!(Page::smallest_iso_for(100.0), Some(Page::A4));
        assert_eq!(Page::smallest_iso_for(400.0), None);
        assert_eq!(
            sheet_svg("DICT_4X4_50", &[(3, "x".into())], 200.0, Page::A3).map(|p| p.len()),
            Ok(1)
        );
        let pages = sheet_svg("DICT_4X4_50", &faces, 45.0, Page::A4).unwrap_or_default();
        assert_eq!(pages.len(), 2);
        assert_eq!(pages[0].matches("<text").count(), 9);
        assert_eq!(pages[1].matches("<text").count(), 1);
        assert!(pages[0].contains(r#"width="210.000mm" height="297.000mm""#));
        assert!(matches!(
            sheet_svg("DICT_4X4_50", &faces, 200.0, Page::A4),
            Err(PrintError::TooLarge { .. })
        ));
        assert!(matches!(
            sheet_svg("DICT_4X4_50", &[(77, String::new())], 45.0, Page::A4),
            Err(PrintError::UnknownMarker { id: 77, .. })
        ));
        assert_eq!(
            sheet_svg("DICT_4X4_50", &[], 45.0, Page::Letter),
            Ok(vec![])
        );
    }

    fn db() -> MarkerDb {
        MarkerDb {
            id_reuse_separation_m: None,
            dictionary: "DICT_4X4_50".into(),
            marker_length_m: 0.2,
            cuboids: vec![
                Cuboid {
                    id: 0,
                    position: Point3::new(1.0, 2.0, 2.5),
                    half_depth_m: 0.135,
                    faces: vec![
                        Face {
                            aruco_id: 0,
                            normal_yaw_rad: -std::f64::consts::FRAC_PI_2,
                        },
                        Face {
                            aruco_id: 1,
                            normal_yaw_rad: 0.0,
                        },
                        Face {
                            aruco_id: 2,
                            normal_yaw_rad: std::f64::consts::FRAC_PI_2,
                        },
                        Face {
                            aruco_id: 3,
                            normal_yaw_rad: std::f64::consts::PI,
                        },
                    ],
                },
                Cuboid {
                    id: 1,
                    position: Point3::new(8.0, 2.0, 2.4),
                    half_depth_m: 0.135,
                    faces: vec![
                        Face {
                            aruco_id: 4,
                            normal_yaw_rad: 30f64.to_radians(),
                        },
                        Face {
                            aruco_id: 5,
                            normal_yaw_rad: 210f64.to_radians() - std::f64::consts::TAU,
                        },
                    ],
                },
            ],
        }
    }

    #[test]
    fn placement_sheet_csv_and_json() {
        let dest = |name: &str, x: f64| Destination {
            id: name.to_lowercase(),
            name: name.into(),
            aliases: vec![],
            category: Category::Room,
            position: Point2::new(x, 3.0),
            approach: None,
            pronunciation: None,
            description: None,
            nearest_marker: None,
        };
        let sheet = PlacementSheet::new(&db(), &[dest("Room 101", 0.0), dest("Lab, east", 9.0)]);
        assert_eq!(sheet.rows.len(), 2);
        assert_eq!(sheet.rows[0].orientation_deg, 0.0);
        assert!((sheet.rows[1].orientation_deg - 30.0).abs() < 1e-9);
        let csv = sheet.to_csv();
        let lines: Vec<&str> = csv.split("\r\n").collect();
        assert_eq!(
            lines[0],
            "cuboid,x_m,y_m,height_m,orientation_deg,faces,nearest_destination"
        );
        assert_eq!(
            lines[1],
            "0,1.000,2.000,2.500,0.0,0@-90.0;1@0.0;2@90.0;3@180.0,Room 101"
        );
        assert_eq!(
            lines[2],
            "1,8.000,2.000,2.400,30.0,4@30.0;5@-150.0,\"Lab, east\""
        );
        assert_eq!(lines.len(), 4);
        let json = sheet.to_json().unwrap_or_default();
        let back: PlacementSheet = serde_json::from_str(&json).unwrap_or_default();
        assert_eq!(back, sheet);
        let labels = face_labels(&db());
        assert_eq!(labels[5], (5, "cuboid 1 · -150°".to_owned()));
    }
}
