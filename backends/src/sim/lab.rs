//! The lab: the paper's second test site, an open-plan room of 1800 sq ft with cubicle
//! spaces for seating, modelled as 15.5 m × 10.8 m = 167.4 m².
//!
//! ```text
//!   y = 10.8 ┌──────┬────┬────┬────┬────┬────┬──────┐
//!            │      │ N1 │ N2 │ N3 │ N4 │ N5 │      │  north row (1.4 m deep)
//!            │      ╵    ╵    ╵    ╵    ╵    ╵      │
//!            │             north aisle (2.0 m)       │
//!            │      ╷    ╷    ╷    ╷    ╷            │
//!            │      │ M1 │ M2 │ M3 │ M4 │       ■    │  middle bank, back to back
//!   EXIT  ◄  │      ├────┼────┼────┼────┤    pillar  │  (spine at y = 6)
//!            │      │ S1 │ S2 │ S3 │ S4 │            │
//!            │      ╵    ╵    ╵    ╵    ╵            │
//!            │ ■ pillar     south aisle (3.2 m)      │
//!            │ ▭▭ table  ╷    ╷    ╷    ╷     printer▐
//!            │           │ T1 │ T2 │ T3 │            │  south row
//!   y = 0    └───────────┴────┴────┴────┴────────────┘
//!          x = 0                                 x = 15.5
//! ```
//!
//! Geometry (world metres, x east, y north; 5 cm cells as in the demo building):
//!
//! - the room is `x ∈ [0, 15.5]`, `y ∈ [0, 10.8]`, inside 0.15 m walls; outside is
//!   unknown;
//! - **cubicles** are 2 m wide and 1.4 m deep, separated by partitions 0.1 m thick and
//!   1.4 m long: five along the north wall (`N1` … `N5`, `x` 3 … 13), a back-to-back
//!   middle bank of four facing north (`M1` … `M4`) and four facing south (`S1` … `S4`,
//!   `x` 3 … 11, `y` 4.6 … 7.4, spine at `y` = 6), and three along the south wall
//!   (`T1` … `T3`, `x` 5 … 11); 16 in all;
//! - the **north aisle** is 2.0 m wide (`y` 7.4 … 9.4), the **south aisle** 3.2 m
//!   (`y` 1.4 … 4.6); the west (`x` 0 … 3) and east (`x` 11 … 15.5) cross aisles join
//!   them round the middle bank;
//! - two 0.4 m pillars, a 1.6 m × 0.9 m meeting table in the south-west corner and a
//!   printer against the east wall; the one door (the exit) is in the west wall at
//!   `y` = 6.
//!
//! Destinations ([`LAB_DESTINATION_IDS`]): `exit`, `printer`, `meeting-table` and the
//! sixteen cubicles `cubicle-n1` … `cubicle-t3` ("Cubicle N1" …). A cubicle's
//! `position` is its desk, 5 cm into the back partition or wall; its `approach` is the
//! free point 0.6 m in front of the desk.
//!
//! Markers: four-face cuboids (20 cm markers, 2.5 m high, [`MARKER_LENGTH_M`]) hang at
//! the edges of the aisles, 0.1 m in front of the partition ends, and in the open
//! corners, never above an aisle's centre line, so a robot driving the aisles always
//! sees some face at less than 60° from its normal. Every free cell with 0.2 m
//! clearance sees a cuboid within the 4.25 m tracking range (tested). There are more
//! faces than `DICT_4X4_50` holds, so the lab uses `DICT_4X4_100`.

use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::{Point2, Point3};
use waymark_maps::destination::{Category, Destination};
use waymark_maps::grid::{FREE, OCCUPIED, OccupancyGrid, UNKNOWN};
use waymark_maps::markers::{Cuboid, Face, MarkerDb};
use waymark_maps::pose::{Pose2, pose2};

use super::building::{
    MARKER_HEIGHT_M, MARKER_LENGTH_M, RESOLUTION_M, Rect, SimBuilding, WALL_M, assemble, fill,
};

/// Width of the lab (west–east), metres.
pub const LAB_WIDTH_M: f64 = 15.5;
/// Depth of the lab (south–north), metres.
pub const LAB_DEPTH_M: f64 = 10.8;
/// Thickness of a cubicle partition, metres.
pub const PARTITION_M: f64 = 0.1;
/// Length of a cubicle partition (the cubicle's depth), metres.
pub const CUBICLE_DEPTH_M: f64 = 1.4;
/// Width of a cubicle between partition centres, metres.
pub const CUBICLE_WIDTH_M: f64 = 2.0;
/// The y of the exit door's centre in the west wall, metres.
pub const DOOR_Y_M: f64 = 6.0;

/// The id of every destination of the lab, in a stable order.
pub const LAB_DESTINATION_IDS: [&str; 19] = [
    "cubicle-n1",
    "cubicle-n2",
    "cubicle-n3",
    "cubicle-n4",
    "cubicle-n5",
    "cubicle-m1",
    "cubicle-m2",
    "cubicle-m3",
    "cubicle-m4",
    "cubicle-s1",
    "cubicle-s2",
    "cubicle-s3",
    "cubicle-s4",
    "cubicle-t1",
    "cubicle-t2",
    "cubicle-t3",
    "printer",
    "meeting-table",
    "exit",
];

/// Unknown margin around the outer walls, metres.
const MARGIN_M: f64 = 0.5;
/// Half-depth of a cuboid (centre to face), metres.
const CUBOID_HALF_DEPTH_M: f64 = 0.125;
/// Distance from a desk to its approach point, metres.
const DESK_APPROACH_M: f64 = 0.6;
/// Distance from a fixture to its approach point, metres.
const APPROACH_M: f64 = 0.4;

const NORTH_ROW_Y0_M: f64 = LAB_DEPTH_M - CUBICLE_DEPTH_M; // 9.4
const BANK_Y0_M: f64 = 4.6;
const BANK_Y1_M: f64 = BANK_Y0_M + 2.0 * CUBICLE_DEPTH_M; // 7.4
const SPINE_Y_M: f64 = (BANK_Y0_M + BANK_Y1_M) / 2.0; // 6.0
const SOUTH_ROW_Y1_M: f64 = CUBICLE_DEPTH_M; // 1.4

const PRINTER: Rect = Rect {
    x0: 14.9,
    y0: 2.0,
    x1: LAB_WIDTH_M,
    y1: 2.6,
};
const TABLE: Rect = Rect {
    x0: 1.2,
    y0: 1.0,
    x1: 2.8,
    y1: 1.9,
};
const PILLARS: [(f64, f64); 2] = [(13.25, 6.0), (4.0, 2.2)];
const PILLAR_SIDE_M: f64 = 0.4;

/// Cuboid floor positions, in id order (ids from 1). All carry four faces.
const CUBOID_SPOTS: [(f64, f64); 18] = [
    // North aisle: north edge in front of N1, N3, N5; south edge in front of M2, M4.
    (4.0, 9.3),
    (8.0, 9.3),
    (12.0, 9.3),
    (6.0, 7.5),
    (10.0, 7.5),
    // South aisle: bank edge in front of S1 … S4; south edge in front of T1 … T3.
    (4.0, 4.5),
    (6.0, 4.5),
    (8.0, 4.5),
    (10.0, 4.5),
    (6.0, 1.5),
    (8.0, 1.5),
    (10.0, 1.5),
    // West aisle, by the door and by the meeting table; south-west corner.
    (0.5, 7.0),
    (0.5, 2.6),
    (3.6, 0.6),
    // East aisle; north-east corner.
    (14.4, 4.0),
    (13.6, 1.0),
    (14.2, 8.6),
];

impl Rect {
    /// A vertical partition centred on `x`, from `y0` to `y1`.
    fn partition_x(x: f64, y0: f64, y1: f64) -> Rect {
        Rect {
            x0: x - PARTITION_M / 2.0,
            y0,
            x1: x + PARTITION_M / 2.0,
            y1,
        }
    }
}

/// Every obstacle inside the room: partitions, pillars, the table and the printer.
fn obstacles() -> Vec<Rect> {
    let mut out = Vec::new();
    // North row: partitions x = 3 … 13 from the north wall.
    for k in 0..6 {
        let x = 3.0 + CUBICLE_WIDTH_M * f64::from(k);
        out.push(Rect::partition_x(x, NORTH_ROW_Y0_M, LAB_DEPTH_M));
    }
    // Middle bank: partitions x = 3 … 11 through both halves, and the spine.
    for k in 0..5 {
        let x = 3.0 + CUBICLE_WIDTH_M * f64::from(k);
        out.push(Rect::partition_x(x, BANK_Y0_M, BANK_Y1_M));
    }
    out.push(Rect {
        x0: 3.0,
        y0: SPINE_Y_M - PARTITION_M / 2.0,
        x1: 11.0,
        y1: SPINE_Y_M + PARTITION_M / 2.0,
    });
    // South row: partitions x = 5 … 11 from the south wall.
    for k in 0..4 {
        let x = 5.0 + CUBICLE_WIDTH_M * f64::from(k);
        out.push(Rect::partition_x(x, 0.0, SOUTH_ROW_Y1_M));
    }
    for (x, y) in PILLARS {
        let h = PILLAR_SIDE_M / 2.0;
        out.push(Rect {
            x0: x - h,
            y0: y - h,
            x1: x + h,
            y1: y + h,
        });
    }
    out.push(TABLE);
    out.push(PRINTER);
    out
}

fn ground_truth() -> OccupancyGrid {
    let pad = WALL_M + MARGIN_M;
    let (x0, x1) = (-pad, LAB_WIDTH_M + pad);
    let (y0, y1) = (-pad, LAB_DEPTH_M + pad);
    let width = ((x1 - x0) / RESOLUTION_M).round() as usize;
    let height = ((y1 - y0) / RESOLUTION_M).round() as usize;
    let mut grid = OccupancyGrid::new(width, height, RESOLUTION_M, [x0, y0], UNKNOWN);
    let room = Rect {
        x0: 0.0,
        y0: 0.0,
        x1: LAB_WIDTH_M,
        y1: LAB_DEPTH_M,
    };
    fill(&mut grid, room.grown(WALL_M), OCCUPIED, |v| v == UNKNOWN);
    fill(&mut grid, room, FREE, |_| true);
    for r in obstacles() {
        fill(&mut grid, r, OCCUPIED, |_| true);
    }
    grid
}

/// One cubicle: its name, desk (in the back partition or wall) and approach point.
fn cubicles() -> Vec<(String, Point2<f64>, Point2<f64>)> {
    let mut out = Vec::new();
    let half = PARTITION_M / 2.0;
    // (row letter, first partition x, count, y of the back's face, +1 when the cubicle
    // opens north)
    let rows: [(&str, f64, i32, f64, f64); 4] = [
        ("N", 3.0, 5, LAB_DEPTH_M, -1.0),
        ("M", 3.0, 4, SPINE_Y_M + half, 1.0),
        ("S", 3.0, 4, SPINE_Y_M - half, -1.0),
        ("T", 5.0, 3, 0.0, 1.0),
    ];
    for (row, x0, count, back_y, open) in rows {
        for k in 0..count {
            let x = x0 + CUBICLE_WIDTH_M * (f64::from(k) + 0.5);
            // The desk is half a cell into the back; the approach 0.6 m in front of it.
            out.push((
                format!("{row}{}", k + 1),
                Point2::new(x, back_y - open * RESOLUTION_M / 2.0),
                Point2::new(x, back_y + open * DESK_APPROACH_M),
            ));
        }
    }
    out
}

fn destinations() -> Vec<Destination> {
    let place = |id: String,
                 name: String,
                 aliases: &[&str],
                 category,
                 (position, approach): (Point2<f64>, Point2<f64>),
                 description: &str| Destination {
        id,
        name,
        aliases: aliases.iter().map(|s| (*s).to_owned()).collect(),
        category,
        position,
        approach: Some(approach),
        pronunciation: None,
        description: Some(description.to_owned()),
        nearest_marker: None,
    };
    let mut out: Vec<Destination> = cubicles()
        .into_iter()
        .map(|(name, desk, approach)| {
            place(
                format!("cubicle-{}", name.to_lowercase()),
                format!("Cubicle {name}"),
                &[],
                Category::Office,
                (desk, approach),
                "The desk is at the back of the cubicle.",
            )
        })
        .collect();
    let printer_y = (PRINTER.y0 + PRINTER.y1) / 2.0;
    out.push(place(
        "printer".to_owned(),
        "Printer".to_owned(),
        &["copier", "printer room"],
        Category::Other,
        (
            Point2::new(PRINTER.x0 + 0.05, printer_y),
            Point2::new(PRINTER.x0 - APPROACH_M, printer_y),
        ),
        "The printer stands against the east wall.",
    ));
    let table_x = (TABLE.x0 + TABLE.x1) / 2.0;
    out.push(place(
        "meeting-table".to_owned(),
        "Meeting table".to_owned(),
        &["table", "meeting"],
        Category::Other,
        (
            Point2::new(table_x, TABLE.y1 - 0.05),
            Point2::new(table_x, TABLE.y1 + APPROACH_M),
        ),
        "The meeting table is in the south-west corner.",
    ));
    out.push(place(
        "exit".to_owned(),
        "Exit".to_owned(),
        &["door", "way out", "entrance"],
        Category::Exit,
        (
            Point2::new(-0.05, DOOR_Y_M),
            Point2::new(APPROACH_M, DOOR_Y_M),
        ),
        "The door is in the west wall.",
    ));
    out
}

fn markers() -> MarkerDb {
    let yaws = [0.0, FRAC_PI_2, PI, -FRAC_PI_2];
    let mut next_face = 0u32;
    let cuboids = CUBOID_SPOTS
        .iter()
        .zip(1u32..)
        .map(|(&(x, y), id)| {
            let faces = yaws
                .iter()
                .map(|&normal_yaw_rad| {
                    next_face += 1;
                    Face {
                        aruco_id: next_face - 1,
                        normal_yaw_rad,
                    }
                })
                .collect();
            Cuboid {
                id,
                position: Point3::new(x, y, MARKER_HEIGHT_M),
                half_depth_m: CUBOID_HALF_DEPTH_M,
                faces,
            }
        })
        .collect();
    MarkerDb {
        id_reuse_separation_m: None,
        dictionary: "DICT_4X4_100".to_owned(),
        marker_length_m: MARKER_LENGTH_M,
        cuboids,
    }
}

/// Where a lab survey starts: 0.8 m inside the door, facing east into the room.
pub fn lab_start_pose() -> Pose2 {
    pose2(0.8, DOOR_Y_M, 0.0)
}

/// The lab (see the module docs): ground-truth grid, destinations with their
/// `nearest_marker` filled (the nearest cuboid in sight of the approach point), and the
/// marker database.
pub fn lab_building() -> SimBuilding {
    assemble(ground_truth(), markers(), destinations())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::building::TRACKING_RANGE_M;
    use std::collections::HashSet;

    #[test]
    fn lab_area_and_layout() {
        let b = lab_building();
        let (free, occupied, unknown) = b.grid.census();
        let area = free as f64 * b.grid.cell_area_m2();
        println!(
            "lab: free area {area:.1} m² of {:.1}",
            LAB_WIDTH_M * LAB_DEPTH_M
        );
        assert!((155.0..167.5).contains(&area), "free area {area} m²");
        assert!(occupied > 0 && unknown > 0);
        let w = b.world();
        // Partitions are 2 cells thick; aisles are at least 1.2 m wide.
        let x = b.grid.cell_at(Point2::new(5.0, 10.0)).unwrap().0;
        let y = b.grid.cell_at(Point2::new(5.0, 10.0)).unwrap().1;
        let thick = (x - 3..=x + 3)
            .filter(|&cx| !b.grid.is_free((cx, y)))
            .count();
        assert_eq!(thick, 2);
        for (a, c) in [
            ((6.0, 7.45), (6.0, 9.35)),  // north aisle
            ((6.0, 1.45), (6.0, 4.55)),  // south aisle
            ((0.05, 6.0), (2.9, 6.0)),   // west aisle
            ((11.1, 6.0), (13.0, 6.0)),  // east aisle, west of the pillar
            ((13.5, 6.0), (15.45, 6.0)), // east of the pillar
        ] {
            let (a, c) = (Point2::new(a.0, a.1), Point2::new(c.0, c.1));
            assert!(w.line_of_sight(a, c) && w.is_free(c), "{a} – {c}");
            assert!((c - a).norm() >= 1.2);
        }
        assert!(w.is_free(lab_start_pose().translation.vector.into()));
        assert_eq!(cubicles().len(), 16);
    }

    #[test]
    fn lab_destinations_are_placed() {
        let b = lab_building();
        let ids: Vec<&str> = b.destinations.iter().map(|d| d.id.as_str()).collect();
        assert_eq!(ids, LAB_DESTINATION_IDS);
        let w = b.world();
        for d in &b.destinations {
            let approach = d.approach.unwrap();
            assert!(w.is_free(approach), "{} approach not free", d.id);
            assert!(!w.is_free(d.position), "{} position not in a wall", d.id);
            assert!(d.nearest_marker.is_some(), "{} has no marker", d.id);
        }
        assert_eq!(b.destination("cubicle-n1").unwrap().name, "Cubicle N1");
        assert_eq!(b.destination("exit").unwrap().category, Category::Exit);
    }

    #[test]
    fn lab_markers_are_unique_and_in_the_dictionary() {
        let b = lab_building();
        assert_eq!(b.markers.dictionary, "DICT_4X4_100");
        let w = b.world();
        let mut faces = HashSet::new();
        for c in &b.markers.cuboids {
            assert!(w.is_free(c.floor_position()), "cuboid {} over a wall", c.id);
            assert_eq!(c.faces.len(), 4);
            for f in &c.faces {
                assert!(f.aruco_id < 100);
                assert!(faces.insert(f.aruco_id));
            }
        }
    }

    /// Every free cell with at least 0.2 m clearance sees a cuboid within 4.25 m.
    #[test]
    fn every_clear_lab_cell_sees_a_marker_in_tracking_range() {
        let b = lab_building();
        let w = b.world();
        let g = &w.grid;
        let r = 4i64; // 0.2 m in cells
        let mut checked = 0;
        let mut blind = Vec::new();
        for y in 0..g.height {
            for x in 0..g.width {
                if !g.is_free((x, y)) {
                    continue;
                }
                let clear = (-r..=r).all(|dy| {
                    (-r..=r).all(|dx| {
                        dx * dx + dy * dy > r * r || {
                            let c = (x as i64 + dx, y as i64 + dy);
                            c.0 >= 0 && c.1 >= 0 && g.is_free((c.0 as usize, c.1 as usize))
                        }
                    })
                });
                if !clear {
                    continue;
                }
                checked += 1;
                let p = g.cell_center((x, y));
                if w.nearest_visible(p, TRACKING_RANGE_M).is_none() {
                    blind.push(p);
                }
            }
        }
        for p in blind.iter().step_by(20) {
            println!("blind: ({:.2}, {:.2})", p.x, p.y);
        }
        assert!(blind.is_empty(), "{} blind cells", blind.len());
        assert!(checked > 40_000, "only {checked} cells checked");
    }
}
