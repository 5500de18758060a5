//! The demo building: a corridor site modelled on the paper's (158 m², 2.16 m wide, one
//! intersection, door recesses).
//!
//! ```text
//!                        y = 14 ┌──┐
//!                               │  │ cross corridor (north arm)
//!                 water fountain│  ▐  (east wall, y = 7)
//!                               │  │
//!   x = 0    102   104   106   RW  │     108   110               x = 48
//!   ┌─────────┬┴┬───┬┴┬───┬┴┬──┬┴┬─┘  └────┬┴┬────┬┴┬──────────────┐
//!  EXIT  ◄ start           main corridor (y 0 .. 2.15)                │
//!   └─────────┬┬┬───┬┬┬───┬┬┬──────┐  ┌────┬┬┬────┬┬┬─────────┬┬┬──┘
//!            101   103   105       │  │    107   109         RE
//!           fire extinguisher ▌    │  │ cross corridor (south arm)
//!              (west wall, y = −6) │  │
//!                        y = −12   └──┘
//! ```
//!
//! Geometry (world metres, x east, y north; the grid has 5 cm cells, 20 cells/m):
//!
//! - the **main corridor** runs west–east, `x ∈ [0, 48]`, `y ∈ [0, 2.15]`: 2.15 m wide
//!   (the paper's 2.16 m rounded to whole 5 cm cells);
//! - the **cross corridor** runs south–north, `x ∈ [20, 22.15]`, `y ∈ [−12, 14]`, and meets
//!   the main corridor at the one **intersection**;
//! - twelve **door recesses**, 1.0 m wide and 0.3 m deep, are cut into the main
//!   corridor's walls: odd rooms (101 … 109) and the east restroom on the south wall, even
//!   rooms (102 … 110) and the west restroom on the north wall; opposite rooms share an x;
//! - walls are 0.15 m thick around everything walkable; every other cell is unknown.
//!
//! The walkable area is 158.1 m² (main 103.2, cross 51.3, recesses 3.6).
//!
//! Destinations ([`DESTINATION_IDS`]): `room-101` … `room-110` ("Room 101" …), two
//! restrooms, `water-fountain`, `fire-extinguisher` and `exit` (the door in the main
//! corridor's west end wall). There are **two restrooms** so that "nearest restroom" has
//! a choice: `restroom-west` ("West restroom", north wall at x = 17.5) and
//! `restroom-east` ("East restroom", south wall at x = 42). Both carry the aliases
//! "restroom", "toilet", "bathroom" and "washroom" (plus "restroom west" / "restroom
//! east"), so a bare "restroom" matches both and walking distance decides. A
//! destination's `position` lies in the wall (the door or fixture, 5 cm into the wall
//! cells); its `approach` is a free point 0.4 m in front of the door plane.
//!
//! Markers: 23 cuboids hang at 2.5 m on the corridors' centre lines: one at the
//! intersection (id 7, four faces), and along each of the four arms, in equal steps of
//! at most 3.75 m, from the intersection to 0.3 m short of the arm's end wall (two faces
//! each, facing along their corridor). Cuboid ids run 1 … 15 along the main corridor from
//! west to east, then 16 … 23 along the cross corridor from south to north; face ids
//! (DICT_4X4_50) run 0 … 47 in the same order, faces of one cuboid by increasing normal
//! yaw (0°, 90°, 180°, 270°).
//!
//! The spacing comes from the detectability model
//! ([`waymark_maps::placement::detection`]): a wearer under a corridor cuboid stands
//! behind both of its faces (a pocket of half a metre or more where neither is seen), so
//! the neighbours must cover it — from right under a cuboid, a neighbour `s` away and up
//! to 1.4 m aside (a door recess) must be within the 4.25 m range:
//! `s ≤ √(4.25² − 1.4²) = 4.0 m`, with a quarter metre to spare; at an end wall the last
//! cuboid's pocket would have no neighbour beyond it, so the last cuboid hangs close to
//! the wall. (On the paper's 5 m grid every pocket is out of its neighbours' range.)
//! Every free cell with 0.2 m clearance detects a face of a cuboid within the
//! 20 cm marker's 4.25 m tracking range (tested).

use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::{Point2, Point3};
use waymark_maps::destination::{Category, Destination};
use waymark_maps::grid::{FREE, OCCUPIED, OccupancyGrid, UNKNOWN};
use waymark_maps::markers::{Cuboid, Face, MarkerDb};
use waymark_maps::placement::detection::Detection;
use waymark_maps::pose::{Pose2, pose2};

use super::world::SimWorld;

/// Side of a grid cell, metres (20 cells/m, as in the paper).
pub const RESOLUTION_M: f64 = 0.05;
/// Width of both corridors, metres.
pub const CORRIDOR_WIDTH_M: f64 = 2.15;
/// Thickness of every wall, metres.
pub const WALL_M: f64 = 0.15;
/// Width of a door recess along the wall, metres.
pub const RECESS_WIDTH_M: f64 = 1.0;
/// Depth of a door recess into the wall, metres.
pub const RECESS_DEPTH_M: f64 = 0.3;
/// Height of the marker face centres above the floor, metres.
pub const MARKER_HEIGHT_M: f64 = 2.5;
/// Largest distance between neighbouring cuboids along a corridor, metres.
pub const MARKER_SPACING_M: f64 = 3.75;
/// The last cuboid of a corridor hangs this far short of the end wall, metres.
const END_INSET_M: f64 = 0.3;
/// Side of the printed markers, metres.
pub const MARKER_LENGTH_M: f64 = 0.20;
/// Tracking range of a [`MARKER_LENGTH_M`] marker (paper, 1920×1080), metres.
pub const TRACKING_RANGE_M: f64 = 4.25;
/// Distance from a door plane to the destination's approach point, metres.
pub const APPROACH_M: f64 = 0.4;

/// The id of every destination of the demo building, in a stable order.
pub const DESTINATION_IDS: [&str; 15] = [
    "room-101",
    "room-102",
    "room-103",
    "room-104",
    "room-105",
    "room-106",
    "room-107",
    "room-108",
    "room-109",
    "room-110",
    "restroom-west",
    "restroom-east",
    "water-fountain",
    "fire-extinguisher",
    "exit",
];

const MAIN_LENGTH_M: f64 = 48.0;
const CROSS_X0_M: f64 = 20.0;
const CROSS_Y0_M: f64 = -12.0;
const CROSS_Y1_M: f64 = 14.0;
/// Unknown margin around the outer walls, metres.
const MARGIN_M: f64 = 0.5;
/// Half-depth of a cuboid (centre to face), metres.
const CUBOID_HALF_DEPTH_M: f64 = 0.125;

/// The centre line of the main corridor (y) and of the cross corridor (x).
const MAIN_CENTRE_Y_M: f64 = CORRIDOR_WIDTH_M / 2.0;
const CROSS_CENTRE_X_M: f64 = CROSS_X0_M + CORRIDOR_WIDTH_M / 2.0;

/// The demo building: ground truth, destinations and markers.
#[derive(Clone, Debug, PartialEq)]
pub struct SimBuilding {
    /// The ground-truth occupancy grid: 0 free, 100 wall, −1 outside.
    pub grid: OccupancyGrid,
    /// The named places, in the order of [`DESTINATION_IDS`].
    pub destinations: Vec<Destination>,
    /// The marker cuboids.
    pub markers: MarkerDb,
}

impl SimBuilding {
    /// The simulated world of this building (grid and markers).
    pub fn world(&self) -> SimWorld {
        SimWorld::new(self.grid.clone(), self.markers.clone())
    }

    /// The destination with an id.
    pub fn destination(&self, id: &str) -> Option<&Destination> {
        self.destinations.iter().find(|d| d.id == id)
    }
}

/// Where a demo walk starts: in the main corridor 0.8 m from the exit door, on the
/// centre line, facing east into the corridor.
pub fn start_pose() -> Pose2 {
    pose2(0.8, MAIN_CENTRE_Y_M, 0.0)
}

/// An axis-aligned rectangle of the floor, world metres (the simulated sites are drawn
/// with it).
#[derive(Clone, Copy, Debug)]
pub(super) struct Rect {
    pub(super) x0: f64,
    pub(super) y0: f64,
    pub(super) x1: f64,
    pub(super) y1: f64,
}

impl Rect {
    pub(super) fn grown(self, by: f64) -> Rect {
        Rect {
            x0: self.x0 - by,
            y0: self.y0 - by,
            x1: self.x1 + by,
            y1: self.y1 + by,
        }
    }
}

/// Which wall of the main corridor a door is in.
#[derive(Clone, Copy, Debug)]
enum Side {
    South,
    North,
}

/// A door in a recess of the main corridor, centred at `x`.
#[derive(Clone, Copy, Debug)]
struct Door {
    x: f64,
    side: Side,
}

impl Door {
    fn recess(self) -> Rect {
        let (y0, y1) = match self.side {
            Side::South => (-RECESS_DEPTH_M, 0.0),
            Side::North => (CORRIDOR_WIDTH_M, CORRIDOR_WIDTH_M + RECESS_DEPTH_M),
        };
        Rect {
            x0: self.x - RECESS_WIDTH_M / 2.0,
            y0,
            x1: self.x + RECESS_WIDTH_M / 2.0,
            y1,
        }
    }

    /// (position in the wall, approach point in the corridor).
    fn points(self) -> (Point2<f64>, Point2<f64>) {
        let (plane, out) = match self.side {
            Side::South => (-RECESS_DEPTH_M, 1.0),
            Side::North => (CORRIDOR_WIDTH_M + RECESS_DEPTH_M, -1.0),
        };
        (
            Point2::new(self.x, plane - out * 0.05),
            Point2::new(self.x, plane + out * APPROACH_M),
        )
    }
}

/// Room doors: (number, x of the door centre). Odd numbers south, even north.
const ROOMS: [(u32, f64); 10] = [
    (101, 4.0),
    (102, 4.0),
    (103, 9.0),
    (104, 9.0),
    (105, 14.0),
    (106, 14.0),
    (107, 27.0),
    (108, 27.0),
    (109, 34.0),
    (110, 34.0),
];
const RESTROOM_WEST: Door = Door {
    x: 17.5,
    side: Side::North,
};
const RESTROOM_EAST: Door = Door {
    x: 42.0,
    side: Side::South,
};

fn room_door(number: u32, x: f64) -> Door {
    Door {
        x,
        side: if number % 2 == 1 {
            Side::South
        } else {
            Side::North
        },
    }
}

fn walkable_rects() -> Vec<Rect> {
    let mut rects = vec![
        // The main corridor.
        Rect {
            x0: 0.0,
            y0: 0.0,
            x1: MAIN_LENGTH_M,
            y1: CORRIDOR_WIDTH_M,
        },
        // The cross corridor.
        Rect {
            x0: CROSS_X0_M,
            y0: CROSS_Y0_M,
            x1: CROSS_X0_M + CORRIDOR_WIDTH_M,
            y1: CROSS_Y1_M,
        },
    ];
    rects.extend(ROOMS.iter().map(|&(n, x)| room_door(n, x).recess()));
    rects.push(RESTROOM_WEST.recess());
    rects.push(RESTROOM_EAST.recess());
    rects
}

/// Fills the cells of a rectangle (edges rounded to cell boundaries), writing `value`
/// only where `only_over` accepts the old value.
pub(super) fn fill(grid: &mut OccupancyGrid, r: Rect, value: i8, only_over: impl Fn(i8) -> bool) {
    let to_cell = |v: f64, o: f64| ((v - o) / grid.resolution).round().max(0.0) as usize;
    let (ox, oy) = (grid.origin[0], grid.origin[1]);
    let (cx0, cx1) = (to_cell(r.x0, ox), to_cell(r.x1, ox).min(grid.width));
    let (cy0, cy1) = (to_cell(r.y0, oy), to_cell(r.y1, oy).min(grid.height));
    for y in cy0..cy1 {
        for x in cx0..cx1 {
            if grid.get((x, y)).is_some_and(&only_over) {
                grid.set((x, y), value);
            }
        }
    }
}

fn ground_truth() -> OccupancyGrid {
    let pad = WALL_M + MARGIN_M;
    let (x0, x1) = (-pad, MAIN_LENGTH_M + pad);
    let (y0, y1) = (CROSS_Y0_M - pad, CROSS_Y1_M + pad);
    let width = ((x1 - x0) / RESOLUTION_M).round() as usize;
    let height = ((y1 - y0) / RESOLUTION_M).round() as usize;
    let mut grid = OccupancyGrid::new(width, height, RESOLUTION_M, [x0, y0], UNKNOWN);
    let rects = walkable_rects();
    for r in &rects {
        fill(&mut grid, r.grown(WALL_M), OCCUPIED, |v| v == UNKNOWN);
    }
    for r in &rects {
        fill(&mut grid, *r, FREE, |_| true);
    }
    grid
}

fn strings(list: &[&str]) -> Vec<String> {
    list.iter().map(|s| (*s).to_owned()).collect()
}

fn destinations() -> Vec<Destination> {
    let place = |id: &str,
                 name: &str,
                 aliases: &[&str],
                 category,
                 pa: (Point2<f64>, Point2<f64>),
                 description: &str| {
        Destination {
            id: id.to_owned(),
            name: name.to_owned(),
            aliases: strings(aliases),
            category,
            position: pa.0,
            approach: Some(pa.1),
            pronunciation: None,
            description: Some(description.to_owned()),
            nearest_marker: None,
        }
    };
    let mut out: Vec<Destination> = ROOMS
        .iter()
        .map(|&(n, x)| {
            place(
                &format!("room-{n}"),
                &format!("Room {n}"),
                &[],
                Category::Room,
                room_door(n, x).points(),
                "The door is in a small recess.",
            )
        })
        .collect();
    out.push(place(
        "restroom-west",
        "West restroom",
        &[
            "restroom",
            "toilet",
            "bathroom",
            "washroom",
            "restroom west",
        ],
        Category::Restroom,
        RESTROOM_WEST.points(),
        "The restroom door is in a small recess.",
    ));
    out.push(place(
        "restroom-east",
        "East restroom",
        &[
            "restroom",
            "toilet",
            "bathroom",
            "washroom",
            "restroom east",
        ],
        Category::Restroom,
        RESTROOM_EAST.points(),
        "The restroom door is in a small recess.",
    ));
    let east_wall = CROSS_X0_M + CORRIDOR_WIDTH_M;
    out.push(place(
        "water-fountain",
        "Water fountain",
        &["fountain", "drinking fountain", "water"],
        Category::WaterFountain,
        (
            Point2::new(east_wall + 0.05, 7.0),
            Point2::new(east_wall - APPROACH_M, 7.0),
        ),
        "The water fountain is on the wall of the corridor.",
    ));
    out.push(place(
        "fire-extinguisher",
        "Fire extinguisher",
        &["extinguisher"],
        Category::FireExtinguisher,
        (
            Point2::new(CROSS_X0_M - 0.05, -6.0),
            Point2::new(CROSS_X0_M + APPROACH_M, -6.0),
        ),
        "The fire extinguisher hangs on the wall of the corridor.",
    ));
    out.push(place(
        "exit",
        "Exit",
        &["main entrance", "way out", "entrance"],
        Category::Exit,
        (
            Point2::new(-0.05, MAIN_CENTRE_Y_M),
            Point2::new(APPROACH_M, MAIN_CENTRE_Y_M),
        ),
        "The exit door is at the end of the corridor.",
    ));
    out
}

fn markers() -> MarkerDb {
    // (floor position, normal yaws of the faces)
    let along_x = [0.0, PI];
    let along_y = [FRAC_PI_2, -FRAC_PI_2];
    let four = [0.0, FRAC_PI_2, PI, -FRAC_PI_2];
    let mut spots: Vec<(Point2<f64>, &[f64])> = Vec::new();
    // Each arm from the intersection to 0.3 m short of its end wall, in equal steps of
    // at most MARKER_SPACING_M (see the module docs): the end cuboid's blind stretch is
    // then mostly wall, and the rest of it within range of its neighbour.
    let steps = |length_m: f64| {
        let reach = length_m - END_INSET_M;
        let n = (reach / MARKER_SPACING_M - 1e-9).ceil().max(1.0) as i32;
        (1..=n).map(move |i| reach * f64::from(i) / f64::from(n))
    };
    let west = steps(CROSS_CENTRE_X_M).map(|d| CROSS_CENTRE_X_M - d);
    let east = steps(MAIN_LENGTH_M - CROSS_CENTRE_X_M).map(|d| CROSS_CENTRE_X_M + d);
    let mut xs: Vec<f64> = west
        .chain(std::iter::once(CROSS_CENTRE_X_M))
        .chain(east)
        .collect();
    xs.sort_by(f64::total_cmp);
    for x in xs {
        let at_cross = (x - CROSS_CENTRE_X_M).abs() < 1e-9;
        let yaws: &[f64] = if at_cross { &four } else { &along_x };
        spots.push((Point2::new(x, MAIN_CENTRE_Y_M), yaws));
    }
    // Cross corridor, south to north, without the intersection.
    let south = steps(MAIN_CENTRE_Y_M - CROSS_Y0_M).map(|d| MAIN_CENTRE_Y_M - d);
    let north = steps(CROSS_Y1_M - MAIN_CENTRE_Y_M).map(|d| MAIN_CENTRE_Y_M + d);
    let mut ys: Vec<f64> = south.chain(north).collect();
    ys.sort_by(f64::total_cmp);
    for y in ys {
        spots.push((Point2::new(CROSS_CENTRE_X_M, y), &along_y));
    }
    let mut next_face = 0u32;
    let cuboids = spots
        .into_iter()
        .zip(1u32..)
        .map(|((at, yaws), id)| {
            let mut yaws = yaws.to_vec();
            yaws.sort_by(|a, b| a.rem_euclid(2.0 * PI).total_cmp(&b.rem_euclid(2.0 * PI)));
            let faces = yaws
                .into_iter()
                .map(|normal_yaw_rad| {
                    next_face += 1;
                    Face {
                        aruco_id: next_face - 1,
                        normal_yaw_rad,
                    }
                })
                .collect();
            Cuboid {
                id,
                position: Point3::new(at.x, at.y, MARKER_HEIGHT_M),
                half_depth_m: CUBOID_HALF_DEPTH_M,
                faces,
            }
        })
        .collect();
    MarkerDb {
        id_reuse_separation_m: None,
        dictionary: "DICT_4X4_50".to_owned(),
        marker_length_m: MARKER_LENGTH_M,
        cuboids,
    }
}

/// The demo building (see the module docs): ground-truth grid, destinations with their
/// `nearest_marker` filled (the nearest cuboid in sight of the approach point), and the
/// marker database.
pub fn demo_building() -> SimBuilding {
    assemble(ground_truth(), markers(), destinations())
}

/// A simulated site from its ground truth, markers and destinations: each destination's
/// `nearest_marker` is filled with the nearest cuboid with a face detectable from its
/// approach point (else the nearest in sight).
pub(super) fn assemble(
    grid: OccupancyGrid,
    markers: MarkerDb,
    mut destinations: Vec<Destination>,
) -> SimBuilding {
    let world = SimWorld::new(grid, markers);
    for d in &mut destinations {
        d.nearest_marker = world
            .nearest_detectable(d.goal(), TRACKING_RANGE_M, &Detection::default())
            .or_else(|| world.nearest_visible(d.goal(), TRACKING_RANGE_M))
            .map(|(id, _)| id);
    }
    let SimWorld { grid, markers } = world;
    SimBuilding {
        grid,
        destinations,
        markers,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;

    #[test]
    fn area_and_widths_follow_the_paper() {
        let b = demo_building();
        let (free, occupied, unknown) = b.grid.census();
        let area = free as f64 * b.grid.cell_area_m2();
        assert!((area - 158.1).abs() < 0.5, "walkable area {area} m²");
        assert!(occupied > 0 && unknown > 0);
        assert_eq!(b.grid.resolution, 0.05);
        // The main corridor is 43 cells (2.15 m) wide away from recesses.
        let x = b.grid.cell_at(Point2::new(2.0, 1.0)).unwrap().0;
        let column_free = (0..b.grid.height)
            .filter(|&y| b.grid.is_free((x, y)))
            .count();
        assert_eq!(column_free, 43);
        // Through the recesses of rooms 101 and 102 it is 2 × 0.3 m deeper.
        let x = b.grid.cell_at(Point2::new(4.0, 1.0)).unwrap().0;
        let column_free = (0..b.grid.height)
            .filter(|&y| b.grid.is_free((x, y)))
            .count();
        assert_eq!(column_free, 55);
        // Walls are 3 cells thick, then unknown.
        let (cx, cy) = b.grid.cell_at(Point2::new(2.0, -0.01)).unwrap();
        assert_eq!(b.grid.get((cx, cy)), Some(OCCUPIED));
        assert_eq!(b.grid.get((cx, cy - 2)), Some(OCCUPIED));
        assert_eq!(b.grid.get((cx, cy - 3)), Some(UNKNOWN));
        // The grid border is unknown all round.
        for x in 0..b.grid.width {
            assert_eq!(b.grid.get((x, 0)), Some(UNKNOWN));
            assert_eq!(b.grid.get((x, b.grid.height - 1)), Some(UNKNOWN));
        }
    }

    #[test]
    fn destinations_are_named_and_placed() {
        let b = demo_building();
        let ids: Vec<&str> = b.destinations.iter().map(|d| d.id.as_str()).collect();
        assert_eq!(ids, DESTINATION_IDS);
        let w = b.world();
        for d in &b.destinations {
            let approach = d.approach.unwrap();
            assert!(w.is_free(approach), "{} approach not free", d.id);
            assert!(!w.is_free(d.position), "{} position not in a wall", d.id);
            let gap = (approach - d.position).norm();
            assert!((0.4..0.5).contains(&gap), "{}: {gap}", d.id);
            assert!(d.nearest_marker.is_some(), "{} has no marker", d.id);
        }
        assert_eq!(b.destination("room-101").unwrap().name, "Room 101");
        // Odd rooms south, even rooms north of the corridor.
        for n in 101..=110 {
            let d = b.destination(&format!("room-{n}")).unwrap();
            assert_eq!(d.position.y < 0.0, n % 2 == 1, "room {n}");
        }
        let exit = b.destination("exit").unwrap();
        assert_eq!(exit.category, Category::Exit);
        assert!(exit.aliases.iter().any(|a| a == "main entrance"));
        assert!(exit.aliases.iter().any(|a| a == "way out"));
        let restrooms = b
            .destinations
            .iter()
            .filter(|d| d.category == Category::Restroom)
            .count();
        assert_eq!(restrooms, 2);
        for id in ["restroom-west", "restroom-east"] {
            let d = b.destination(id).unwrap();
            for a in ["restroom", "toilet", "bathroom", "washroom"] {
                assert!(d.aliases.iter().any(|x| x == a), "{id} lacks {a}");
            }
        }
    }

    #[test]
    fn start_pose_faces_into_the_corridor_near_the_exit() {
        let b = demo_building();
        let w = b.world();
        let start = start_pose();
        let p = waymark_maps::pose::position(&start);
        assert!(w.is_free(p));
        assert!((p - b.destination("exit").unwrap().position).norm() < 1.0);
        let ahead = start * Point2::new(3.0, 0.0);
        assert!(w.line_of_sight(p, ahead));
    }

    #[test]
    fn marker_ids_are_unique_and_in_the_dictionary() {
        let b = demo_building();
        assert_eq!(b.markers.dictionary, "DICT_4X4_50");
        assert_eq!(b.markers.marker_length_m, 0.20);
        assert_eq!(b.markers.cuboids.len(), 23);
        let mut faces = HashSet::new();
        let mut cuboids = HashSet::new();
        let w = b.world();
        for c in &b.markers.cuboids {
            assert!(cuboids.insert(c.id));
            assert_eq!(c.position.z, MARKER_HEIGHT_M);
            assert!(w.is_free(c.floor_position()));
            let at_intersection = (c.position.x - CROSS_CENTRE_X_M).abs() < 1e-9
                && (c.position.y - MAIN_CENTRE_Y_M).abs() < 1e-9;
            assert_eq!(c.faces.len(), if at_intersection { 4 } else { 2 });
            for f in &c.faces {
                assert!(f.aruco_id < 50);
                assert!(faces.insert(f.aruco_id), "face {} twice", f.aruco_id);
            }
        }
        assert_eq!(b.markers.cuboid(7).unwrap().faces.len(), 4);
    }

    /// Every free cell with at least 0.2 m clearance detects a face of a cuboid within
    /// 4.25 m (the detectability model: failed at the old 5 m spacing).
    #[test]
    fn every_clear_cell_sees_a_marker_in_tracking_range() {
        let b = demo_building();
        let w = b.world();
        let g = &w.grid;
        let r = 4i64; // 0.2 m in cells
        let mut checked = 0;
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
                assert!(
                    w.nearest_detectable(p, TRACKING_RANGE_M, &Detection::default())
                        .is_some(),
                    "no marker face detectable from ({:.2}, {:.2})",
                    p.x,
                    p.y
                );
            }
        }
        assert!(checked > 40_000, "only {checked} cells checked");
    }
}
