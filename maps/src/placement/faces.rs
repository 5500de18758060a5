//! The ArUco faces of every cuboid, and the marker database the localizer needs.
//!
//! A cuboid carries four faces, normals 90° apart, so it is seen from every side (the
//! paper's 360° markers). In a corridor, where only two opposite directions see it, it
//! carries two faces looking along the corridor. The layout is read from the grid
//! ([`face_layout`]): the free sight is cast from the cuboid's floor position along
//! [`FaceConfig::axes`] axes (the grid's own axes among them), both ways. The cuboid
//! stands in a **corridor** along an axis when the sight across that axis is shorter than
//! [`FaceConfig::corridor_sight_m`] on both sides and the sight along it (both ways) is
//! at least twice the sight across; of several such axes the narrowest across wins. It
//! then gets two faces, facing both ways along the corridor. Otherwise it gets four,
//! squared to the axis of longest sight.
//!
//! Ids are deterministic: cuboids are numbered from 0 in order of their floor position
//! (x, then y, at millimetre precision), faces in order of increasing normal yaw (in
//! `(-π, π]`, [`crate::angle::normalize`]), and ArUco ids run on from cuboid to cuboid,
//! so every face of the building has its own id. The dictionary is the smallest 4×4 one
//! that holds them all ([`dictionary_for_faces`]).

use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::{Point2, Point3, Vector2};
use serde::{Deserialize, Serialize};

use super::Candidate;
use crate::angle::normalize;
use crate::aruco_dict::{DICTIONARIES, smallest_dictionary_for};
use crate::grid::OccupancyGrid;
use crate::markers::{Cuboid, Face, MarkerDb};

/// Settings of the faces and the marker database. Distances in metres.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FaceConfig {
    /// Side of each face's black square (the ArUco marker length).
    pub marker_length_m: f64,
    /// Height of the face centres above the floor.
    pub hanging_height_m: f64,
    /// Distance from the cuboid's centre to each face: half the cuboid's side. The
    /// default 0.135 m makes a 27 cm cube, a 20 cm marker with its one-module quiet zone.
    pub half_depth_m: f64,
    /// A cuboid is in a corridor when the sight across its main axis is shorter than
    /// this on both sides together, twice this value.
    pub corridor_sight_m: f64,
    /// Sight is cast at most this far (the tracking range is a good value).
    pub sight_cap_m: f64,
    /// Number of axes tried for the main axis, evenly spread over 180° from the grid's
    /// x axis; a multiple of 2 keeps the grid's y axis among them (default 8: 22.5°).
    pub axes: usize,
    /// When a building has more faces than the largest dictionary has ids, ids are
    /// reused, but only between cuboids at least this far apart (default: twice the
    /// paper's cut-off distance at which a 20 cm marker is still detected, 2 × 8.35 m),
    /// so no two faces with one id can ever be in view together.
    pub id_reuse_separation_m: f64,
}

/// The paper's cut-off distance per metre of marker side (20 cm → 8.35 m): beyond it a
/// marker is not even detected.
pub const CUTOFF_RANGE_PER_MARKER_M: f64 = 41.75;

impl Default for FaceConfig {
    fn default() -> Self {
        Self {
            marker_length_m: 0.20,
            hanging_height_m: 2.5,
            half_depth_m: 0.135,
            corridor_sight_m: 1.5,
            sight_cap_m: super::tracking_range_m(0.20),
            axes: 8,
            id_reuse_separation_m: 2.0 * CUTOFF_RANGE_PER_MARKER_M * 0.20,
        }
    }
}

impl FaceConfig {
    /// The faces of a placement with this range and marker side: the defaults with the
    /// marker's side, and the sight for the corridor test never capped below the default
    /// (it needs sight along the corridor of twice its width, even for short ranges).
    /// Coverage and the marker database both take their layouts from it, so the faces
    /// the placement counted on are the faces printed.
    pub fn for_placement(range_m: f64, marker_length_m: f64) -> Self {
        let defaults = FaceConfig::default();
        FaceConfig {
            marker_length_m,
            sight_cap_m: range_m.max(defaults.sight_cap_m),
            ..defaults
        }
    }
}

/// Why a marker database could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum FacesError {
    /// More faces than the largest 4×4 dictionary has ids.
    #[error(
        "{faces} marker faces on {cuboids} cuboids need more ids than the largest 4×4 ArUco dictionary has (DICT_4X4_1000: 1000 ids), even reusing ids between distant cuboids; place fewer cuboids (a longer range, larger markers) or split the building"
    )]
    TooManyFaces {
        /// Faces needed.
        faces: usize,
        /// Cuboids placed.
        cuboids: usize,
    },
    /// A cuboid position is not a finite point.
    #[error("cuboid position {index} is not finite: ({x}, {y})")]
    NonFinitePosition {
        /// Index of the position in the input.
        index: usize,
        /// Its x.
        x: f64,
        /// Its y.
        y: f64,
    },
}

/// Which faces a cuboid carries.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaceLayout {
    /// Two faces, facing both ways along a corridor whose axis has this world yaw.
    Corridor {
        /// World yaw of the corridor axis, radians.
        axis_yaw_rad: f64,
    },
    /// Four faces, along the main axis (this world yaw) and across it.
    AllRound {
        /// World yaw of the main axis, radians.
        axis_yaw_rad: f64,
    },
}

impl FaceLayout {
    /// The world yaws of the face normals, normalised and ascending.
    pub fn normal_yaws(&self) -> Vec<f64> {
        let (axis, steps, step) = match *self {
            FaceLayout::Corridor { axis_yaw_rad } => (axis_yaw_rad, 2, PI),
            FaceLayout::AllRound { axis_yaw_rad } => (axis_yaw_rad, 4, FRAC_PI_2),
        };
        let mut yaws: Vec<f64> = (0..steps)
            .map(|i| normalize(axis + f64::from(i) * step))
            .collect();
        yaws.sort_by(f64::total_cmp);
        yaws
    }

    /// Number of faces.
    pub fn face_count(&self) -> usize {
        match self {
            FaceLayout::Corridor { .. } => 2,
            FaceLayout::AllRound { .. } => 4,
        }
    }
}

/// Free sight from `from` in world direction `yaw_rad`: how far the ray stays in free
/// cells, capped at `cap_m` (0 when `from` is not free). Half-cell steps.
pub fn sight_m(grid: &OccupancyGrid, from: Point2<f64>, yaw_rad: f64, cap_m: f64) -> f64 {
    let step = grid.resolution / 2.0;
    if !(step > 0.0 && cap_m.is_finite()) {
        return 0.0;
    }
    // The inverse pose once: this runs for every candidate of a placement.
    let grid_from_world = grid.world_from_grid().inverse();
    let free = |p: Point2<f64>| {
        grid.cell_at_with(&grid_from_world, p)
            .is_some_and(|c| grid.is_free(c))
    };
    if !free(from) {
        return 0.0;
    }
    let dir = Vector2::new(yaw_rad.cos(), yaw_rad.sin());
    let mut t = 0.0;
    while t < cap_m {
        let next = (t + step).min(cap_m);
        if !free(from + dir * next) {
            return t;
        }
        t = next;
    }
    cap_m
}

/// How much narrower (relative) an off-grid axis must be to win over a grid axis.
const OFF_GRID_MARGIN: f64 = 0.15;

/// The face layout of a cuboid standing at `at` (see the module docs).
pub fn face_layout(grid: &OccupancyGrid, at: Point2<f64>, cfg: &FaceConfig) -> FaceLayout {
    let axes = cfg.axes.max(2);
    let base = grid.origin[2];
    let axis_yaw = |k: usize| base + PI * k as f64 / axes as f64;
    let sights: Vec<(f64, f64)> = (0..axes)
        .map(|k| {
            let yaw = axis_yaw(k);
            (
                sight_m(grid, at, yaw, cfg.sight_cap_m),
                sight_m(grid, at, yaw + PI, cfg.sight_cap_m),
            )
        })
        .collect();
    let width = |k: usize| {
        let across = sights[(k + axes / 2) % axes];
        across.0 + across.1
    };
    let length = |k: usize| sights[k].0 + sights[k].1;
    // Corridor axes: short sight across on both sides, and at least twice as long along
    // as across. The narrowest wins; a later axis must beat an earlier one by more than a
    // cell, so the grid's own axes win ties. An axis off the grid's own (buildings are
    // mostly orthogonal) must be narrower by more than OFF_GRID_MARGIN: a door recess
    // beside the cuboid widens the sight across a grid axis a little and must not tilt
    // the faces off the corridor.
    let quarter = (axes / 4).max(1);
    let score = |k: usize| {
        let w = width(k);
        if k.is_multiple_of(quarter) {
            w
        } else {
            w * (1.0 + OFF_GRID_MARGIN)
        }
    };
    let mut corridor: Option<usize> = None;
    for k in 0..axes {
        let across = sights[(k + axes / 2) % axes];
        // Across both sides together: a cuboid off the corridor's centre line, beside a
        // door recess, sees farther on one side than `corridor_sight_m`, but the corridor
        // is no wider for that.
        let narrow = across.0 + across.1 < 2.0 * cfg.corridor_sight_m;
        if narrow
            && length(k) >= 2.0 * width(k)
            && corridor.is_none_or(|b| score(k) < score(b) - grid.resolution)
        {
            corridor = Some(k);
        }
    }
    if let Some(k) = corridor {
        return FaceLayout::Corridor {
            axis_yaw_rad: normalize(axis_yaw(k)),
        };
    }
    // Otherwise four faces, squared to the longest axis (ties as above).
    let mut best = 0;
    for k in 0..axes {
        if length(k) > length(best) + grid.resolution {
            best = k;
        }
    }
    FaceLayout::AllRound {
        axis_yaw_rad: normalize(axis_yaw(best)),
    }
}

/// The smallest 4×4 dictionary with ids for `faces` faces, or
/// [`FacesError::TooManyFaces`] beyond 1000.
pub fn dictionary_for_faces(faces: usize, cuboids: usize) -> Result<&'static str, FacesError> {
    smallest_dictionary_for(faces).ok_or(FacesError::TooManyFaces { faces, cuboids })
}

/// The marker database for cuboids at `positions` (floor points): layouts from the grid,
/// deterministic ids (see the module docs), hanging height, depth and marker length from
/// `cfg`.
pub fn marker_db(
    grid: &OccupancyGrid,
    positions: &[Point2<f64>],
    cfg: &FaceConfig,
) -> Result<MarkerDb, FacesError> {
    if let Some((index, p)) = positions
        .iter()
        .enumerate()
        .find(|(_, p)| !(p.x.is_finite() && p.y.is_finite()))
    {
        return Err(FacesError::NonFinitePosition {
            index,
            x: p.x,
            y: p.y,
        });
    }
    let mut order: Vec<Point2<f64>> = positions.to_vec();
    let mm = |v: f64| (v * 1000.0).round() as i64;
    order.sort_by(|a, b| {
        (mm(a.x), mm(a.y))
            .cmp(&(mm(b.x), mm(b.y)))
            .then(a.x.total_cmp(&b.x))
            .then(a.y.total_cmp(&b.y))
    });
    let layouts: Vec<FaceLayout> = order.iter().map(|&p| face_layout(grid, p, cfg)).collect();
    let faces: usize = layouts.iter().map(FaceLayout::face_count).sum();
    let ids = if faces <= max_faces() {
        // Every face its own id, in order.
        let mut next = 0u32;
        layouts
            .iter()
            .map(|l| {
                (0..l.face_count())
                    .map(|_| {
                        next += 1;
                        next - 1
                    })
                    .collect::<Vec<u32>>()
            })
            .collect::<Vec<_>>()
    } else {
        reuse_ids(&order, &layouts, cfg.id_reuse_separation_m)
    };
    let reused = faces > max_faces();
    let highest = ids
        .iter()
        .flatten()
        .copied()
        .max()
        .map_or(0, |m| m as usize + 1);
    let dictionary =
        dictionary_for_faces(highest, order.len()).map_err(|_| FacesError::TooManyFaces {
            faces,
            cuboids: order.len(),
        })?;
    let cuboids = order
        .iter()
        .zip(&layouts)
        .zip(&ids)
        .enumerate()
        .map(|(i, ((p, layout), ids))| Cuboid {
            id: i as u32,
            position: Point3::new(p.x, p.y, cfg.hanging_height_m),
            half_depth_m: cfg.half_depth_m,
            faces: layout
                .normal_yaws()
                .into_iter()
                .zip(ids)
                .map(|(normal_yaw_rad, &aruco_id)| Face {
                    aruco_id,
                    normal_yaw_rad,
                })
                .collect(),
        })
        .collect();
    Ok(MarkerDb {
        dictionary: dictionary.to_owned(),
        marker_length_m: cfg.marker_length_m,
        cuboids,
        id_reuse_separation_m: reused.then_some(cfg.id_reuse_separation_m),
    })
}

/// Ids for the faces of cuboids at `positions` (in order) such that two faces with the
/// same id are on cuboids at least `separation_m` apart: greedy colouring, each cuboid
/// taking the lowest ids its neighbours within the separation do not use.
fn reuse_ids(
    positions: &[Point2<f64>],
    layouts: &[FaceLayout],
    separation_m: f64,
) -> Vec<Vec<u32>> {
    let sep = separation_m.max(1e-3);
    let key = |p: &Point2<f64>| ((p.x / sep).floor() as i64, (p.y / sep).floor() as i64);
    let mut buckets: std::collections::HashMap<(i64, i64), Vec<usize>> =
        std::collections::HashMap::new();
    let mut out: Vec<Vec<u32>> = Vec::with_capacity(positions.len());
    for (i, (p, layout)) in positions.iter().zip(layouts).enumerate() {
        let (kx, ky) = key(p);
        let mut used: Vec<u32> = Vec::new();
        for dx in -1..=1 {
            for dy in -1..=1 {
                for &j in buckets
                    .get(&(kx + dx, ky + dy))
                    .map(Vec::as_slice)
                    .unwrap_or(&[])
                {
                    if (positions[j] - p).norm() < sep {
                        used.extend_from_slice(&out[j]);
                    }
                }
            }
        }
        used.sort_unstable();
        used.dedup();
        let mut ids = Vec::with_capacity(layout.face_count());
        let mut candidate = 0u32;
        let mut u = 0;
        while ids.len() < layout.face_count() {
            while u < used.len() && used[u] < candidate {
                u += 1;
            }
            if u < used.len() && used[u] == candidate {
                candidate += 1;
                continue;
            }
            ids.push(candidate);
            candidate += 1;
        }
        out.push(ids);
        buckets.entry((kx, ky)).or_default().push(i);
    }
    out
}

/// [`marker_db`] for the cuboids of a placement.
pub fn marker_db_for(
    grid: &OccupancyGrid,
    markers: &[Candidate],
    cfg: &FaceConfig,
) -> Result<MarkerDb, FacesError> {
    let positions: Vec<Point2<f64>> = markers.iter().map(|c| c.position).collect();
    marker_db(grid, &positions, cfg)
}

/// The largest number of faces any dictionary waymark knows can label.
pub fn max_faces() -> usize {
    DICTIONARIES.last().map_or(0, |&(_, n)| n as usize)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{FREE, OCCUPIED};
    use std::collections::HashSet;

    /// Two 2 m wide corridors crossing: one along x (y 4..6 m, x 0..20 m) and one
    /// along y (x 9..11 m, y 0..10 m), walls everywhere else. 0.1 m cells.
    fn cross() -> OccupancyGrid {
        let mut g = OccupancyGrid::new(200, 100, 0.1, [0.0, 0.0], OCCUPIED);
        for y in 0..100 {
            for x in 0..200 {
                let in_x = (1..199).contains(&x) && (40..60).contains(&y);
                let in_y = (90..110).contains(&x) && (1..99).contains(&y);
                if in_x || in_y {
                    g.set((x, y), FREE);
                }
            }
        }
        g
    }

    #[test]
    fn corridor_gets_two_faces_along_it_and_intersection_four() {
        let g = cross();
        let cfg = FaceConfig::default();
        let along_x = face_layout(&g, Point2::new(4.05, 5.05), &cfg);
        assert_eq!(along_x, FaceLayout::Corridor { axis_yaw_rad: 0.0 });
        assert_eq!(along_x.normal_yaws(), vec![0.0, PI]);
        let along_y = face_layout(&g, Point2::new(10.05, 2.05), &cfg);
        let FaceLayout::Corridor { axis_yaw_rad } = along_y else {
            panic!("{along_y:?}");
        };
        assert!((axis_yaw_rad - FRAC_PI_2).abs() < 1e-12);
        let at_cross = face_layout(&g, Point2::new(10.05, 5.05), &cfg);
        assert_eq!(at_cross, FaceLayout::AllRound { axis_yaw_rad: 0.0 });
        let yaws = at_cross.normal_yaws();
        assert_eq!(yaws.len(), 4);
        for (y, want) in yaws.iter().zip([-FRAC_PI_2, 0.0, FRAC_PI_2, PI]) {
            assert!((y - want).abs() < 1e-12, "{yaws:?}");
        }
        // A wide hall gets four faces.
        let hall = OccupancyGrid::new(100, 100, 0.1, [0.0, 0.0], FREE);
        assert_eq!(
            face_layout(&hall, Point2::new(5.0, 5.0), &cfg).face_count(),
            4
        );
    }

    #[test]
    fn database_ids_are_deterministic_and_unique() {
        let g = cross();
        let cfg = FaceConfig::default();
        let pts = [
            Point2::new(10.05, 5.05),
            Point2::new(16.05, 5.05),
            Point2::new(4.05, 5.05),
            Point2::new(10.05, 2.05),
        ];
        let db = marker_db(&g, &pts, &cfg).unwrap_or_default();
        assert_eq!(db.dictionary, "DICT_4X4_50");
        assert_eq!(db.marker_length_m, 0.2);
        let ids: Vec<u32> = db.cuboids.iter().map(|c| c.id).collect();
        assert_eq!(ids, vec![0, 1, 2, 3]);
        // x, then y: 4.05; 10.05 (y 2.05); 10.05 (y 5.05); 16.05.
        let xs: Vec<(f64, f64)> = db
            .cuboids
            .iter()
            .map(|c| (c.position.x, c.position.y))
            .collect();
        assert_eq!(
            xs,
            vec![(4.05, 5.05), (10.05, 2.05), (10.05, 5.05), (16.05, 5.05)]
        );
        let counts: Vec<usize> = db.cuboids.iter().map(|c| c.faces.len()).collect();
        assert_eq!(counts, vec![2, 2, 4, 2]);
        let aruco: Vec<u32> = db
            .cuboids
            .iter()
            .flat_map(|c| c.faces.iter().map(|f| f.aruco_id))
            .collect();
        assert_eq!(aruco, (0..10).collect::<Vec<u32>>());
        assert!(db.cuboids.iter().all(|c| {
            c.position.z == 2.5
                && c.half_depth_m == 0.135
                && c.faces
                    .windows(2)
                    .all(|w| w[0].normal_yaw_rad < w[1].normal_yaw_rad)
        }));
        // The input order does not matter.
        let mut rev = pts;
        rev.reverse();
        assert_eq!(marker_db(&g, &rev, &cfg), Ok(db));
    }

    #[test]
    fn large_buildings_reuse_ids_only_far_apart() {
        // 600 cuboids 5 m apart in a 125 m × 125 m hall: 2400 faces > 1000 ids.
        let hall = OccupancyGrid::new(250, 250, 0.5, [0.0, 0.0], FREE);
        let cfg = FaceConfig::default();
        let pts: Vec<Point2<f64>> = (0..600)
            .map(|i| Point2::new(2.5 + 5.0 * (i % 25) as f64, 2.5 + 5.0 * (i / 25) as f64))
            .collect();
        let db = marker_db(&hall, &pts, &cfg).unwrap();
        assert_eq!(db.id_reuse_separation_m, Some(cfg.id_reuse_separation_m));
        let faces: Vec<(u32, Point2<f64>)> = db
            .cuboids
            .iter()
            .flat_map(|c| {
                c.faces
                    .iter()
                    .map(move |f| (f.aruco_id, c.floor_position()))
            })
            .collect();
        assert!(faces.len() > 1000);
        assert!(faces.iter().all(|(id, _)| *id < 1000));
        for (i, (a, pa)) in faces.iter().enumerate() {
            for (b, pb) in &faces[i + 1..] {
                if a == b && pa != pb {
                    assert!(
                        (pa - pb).norm() >= cfg.id_reuse_separation_m,
                        "id {a} at {pa} and {pb}"
                    );
                }
            }
        }
        // The face near a position is the one in view there.
        let (c, _) = db.face_near(faces[0].0, faces[0].1).unwrap();
        assert_eq!(c.floor_position(), faces[0].1);
    }

    #[test]
    fn dictionary_grows_with_the_faces_and_stops_at_1000() {
        let hall = OccupancyGrid::new(400, 400, 0.1, [0.0, 0.0], FREE);
        let cfg = FaceConfig {
            sight_cap_m: 2.0,
            ..FaceConfig::default()
        };
        let pts = |n: usize| -> Vec<Point2<f64>> {
            (0..n)
                .map(|i| Point2::new(2.0 + (i % 30) as f64, 2.0 + (i / 30) as f64))
                .collect()
        };
        let dict = |n| marker_db(&hall, &pts(n), &cfg).map(|db| db.dictionary);
        assert_eq!(dict(12).as_deref(), Ok("DICT_4X4_50")); // 48 faces
        assert_eq!(dict(13).as_deref(), Ok("DICT_4X4_100")); // 52
        assert_eq!(dict(25).as_deref(), Ok("DICT_4X4_100")); // 100
        assert_eq!(dict(26).as_deref(), Ok("DICT_4X4_250"));
        assert_eq!(dict(63).as_deref(), Ok("DICT_4X4_1000"));
        assert_eq!(dict(250).as_deref(), Ok("DICT_4X4_1000")); // 1000
        // 251 cuboids in 30 m × 9 m reuse ids beyond the 1000 (they are up to 30 m
        // apart); with a separation longer than the hall none can be reused: an error.
        assert!(
            marker_db(&hall, &pts(251), &cfg).is_ok_and(|db| db.id_reuse_separation_m.is_some())
        );
        let no_reuse = FaceConfig {
            id_reuse_separation_m: 1000.0,
            ..cfg
        };
        let err = marker_db(&hall, &pts(251), &no_reuse);
        assert_eq!(
            err,
            Err(FacesError::TooManyFaces {
                faces: 1004,
                cuboids: 251
            })
        );
        let msg = err.map(|_| String::new()).unwrap_or_else(|e| e.to_string());
        assert!(
            msg.contains("1004") && msg.contains("DICT_4X4_1000"),
            "{msg}"
        );
        let db = marker_db(&hall, &pts(250), &cfg).unwrap_or_default();
        let ids: HashSet<u32> = db
            .cuboids
            .iter()
            .flat_map(|c| c.faces.iter().map(|f| f.aruco_id))
            .collect();
        assert_eq!(ids.len(), 1000);
        assert_eq!(max_faces(), 1000);
        assert!(matches!(
            marker_db(&hall, &[Point2::new(f64::NAN, 0.0)], &cfg),
            Err(FacesError::NonFinitePosition { index: 0, .. })
        ));
    }

    #[test]
    fn sight_stops_at_walls() {
        let g = cross();
        let s = sight_m(&g, Point2::new(4.05, 5.05), FRAC_PI_2, 10.0);
        assert!((s - 0.9).abs() <= 0.05, "{s}");
        assert_eq!(sight_m(&g, Point2::new(4.05, 5.05), 0.0, 3.0), 3.0);
        assert_eq!(sight_m(&g, Point2::new(0.05, 0.05), 0.0, 3.0), 0.0);
    }
}
