//! The [`MapBundle`]: the one artefact that crosses phases.
//!
//! Mapping produces the occupancy grid and the markers, preparation adds the path graph
//! and the destinations, navigation fetches the whole bundle at start-up. It is stored
//! as JSON in the stable format below.
//!
//! # Format, version 1
//!
//! One UTF-8 JSON object. Readers ignore keys they do not know, so a writer may add keys
//! without changing the version; anything a version-1 reader would misread needs a new
//! `format_version`, which older readers refuse ([`BundleError::UnsupportedVersion`]).
//! All lengths are metres, angles radians, points `[x, y]` or `[x, y, z]` arrays in the
//! world frame.
//!
//! | key | JSON | meaning |
//! |---|---|---|
//! | `format_version` | integer | `1` ([`FORMAT_VERSION`]) |
//! | `provenance.created_at` | string | when the bundle was made, RFC 3339 UTC |
//! | `provenance.tool_version` | string | the program and version that made it |
//! | `provenance.source` | string | where the map came from (`demo building`, a `map.yaml` path) |
//! | `provenance.notes` | array of strings | free remarks, may be absent |
//! | `grid.width`, `grid.height` | integers | cells; `width × height ≤ 400 000 000` |
//! | `grid.resolution` | number | side of a cell |
//! | `grid.origin` | `[x, y, yaw]` | world pose of the lower-left corner of cell (0, 0) |
//! | `grid.encoding` | string | `"rle_base64"` or `"base64"`, see below |
//! | `grid.data` | string | the cells, standard base64 (RFC 4648, `+/`, `=` padding) |
//! | `graph.nodes[]` | objects | `position [x, y]`, `clearance_m`, `kind` (`junction`, `end`, `loop`), `component` |
//! | `graph.edges[]` | objects | `from`, `to` (node indices), `polyline [[x, y], …]`, `length_m`, `min_clearance_m` |
//! | `graph.component_count` | integer | number of connected components |
//! | `destinations[]` | objects | `id` (unique), `name`, `aliases []`, `category` (`room`, `restroom`, `water_fountain`, `exit`, `elevator`, `stairs`, `fire_extinguisher`, `office`, `other`), `position [x, y]`, `approach` (`[x, y]` or null), `pronunciation`, `description` (string or null), `nearest_marker` (cuboid id or null) |
//! | `markers.dictionary` | string | ArUco dictionary, e.g. `DICT_4X4_50` |
//! | `markers.marker_length_m` | number | side of every face's black square |
//! | `markers.cuboids[]` | objects | `id` (unique), `position [x, y, z]`, `half_depth_m`, `faces [{aruco_id, normal_yaw_rad}]` (ArUco ids unique in the bundle, unless `markers.id_reuse_separation_m` is set: then faces sharing an id are on cuboids at least that far apart) |
//! | `placement` | object, may be absent | the marker placement plan ([`PlacementRecord`]); absent (or `null`) when the bundle has none |
//! | `placement.algorithm` | string | `paper` or `better`, as `placement.placement.algorithm` |
//! | `placement.range_m` | number | the tracking range the plan was made for, as `placement.placement.range_m` |
//! | `placement.placement` | object | `algorithm`, `range_m`, `markers [{cell [x, y] (grid column, row), position [x, y], clearance_m}]`, `coverable_cells`, `covered_cells`, `uncoverable [[x, y], …]`, `lower_bound` (`{markers, optimal, lp_value}` or null) |
//! | `placement.association` | object | `edge_points` (per graph edge, per polyline point: cuboid id or null), `nodes` (per graph node: cuboid id or null), `uncovered_points [[x, y], …]` |
//! | `placement.audit` | object | the hand-over audit: `failures [{edge, at [x, y], from_m, to_m, kind, before, after, suggestion}]` (`kind` is `"uncovered"` or `{"short_overlap": {"overlap_m": …}}`; `before`, `after` cuboid ids or null; `suggestion` `[x, y]` or null), `checked_edges`, `checked_points`, `handover_margin_m` |
//!
//! `placement` was added to version 1 without a version change: readers that do not know
//! it ignore it, and bundles written before it load with no placement plan.
//!
//! ## Grid cells
//!
//! The cells are the grid's `data` (row 0 at the bottom, `width × height` values in
//! `-1..=100`), each as one byte (two's complement, so `-1` is `0xFF`), then encoded:
//!
//! - `base64`: the bytes themselves.
//! - `rle_base64`: runs, each an unsigned LEB128 varint count (`≥ 1`) followed by the
//!   value byte; counts add up to `width × height`. Adjacent runs may share a value.
//!
//! The writer picks whichever is shorter, so a building-sized map of 8.4 M cells takes a
//! few hundred kilobytes, and even a grid of noise at most 4/3 byte per cell.

use std::collections::HashSet;

use serde::{Deserialize, Serialize};

use crate::destination::Destination;
use crate::graph::PathGraph;
use crate::grid::OccupancyGrid;
use crate::markers::MarkerDb;
use crate::placement::association::Association;
use crate::placement::audit::{AuditReport, GapKind};
use crate::placement::{Algorithm, Placement};

/// The bundle format version this build writes, and the newest it reads.
pub const FORMAT_VERSION: u32 = 1;

/// Why a bundle could not be read, written or trusted.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BundleError {
    /// The bytes are not a bundle: not JSON, truncated, a key missing or of the wrong
    /// type, or grid cells that do not decode. Retrying the same bytes does not help;
    /// fetching or copying the bundle again may.
    #[error("map bundle is corrupt or truncated")]
    Corrupt(#[source] serde_json::Error),
    /// The bundle's `format_version` is one this build does not read (usually a newer
    /// waymark wrote it). Retrying does not help; update this program.
    #[error(
        "map bundle has format version {found}, but this build reads versions 1 to {supported}; update waymark to read it"
    )]
    UnsupportedVersion {
        /// The version in the bundle.
        found: u32,
        /// The newest version this build reads ([`FORMAT_VERSION`]).
        supported: u32,
    },
    /// The bundle is well formed but inconsistent (grid length, node index out of
    /// range, duplicate destination id, non-finite coordinate, …). Retrying does not
    /// help; the bundle must be rebuilt.
    #[error("map bundle is inconsistent: {0}")]
    Invalid(String),
    /// The bundle could not be serialised. Does not happen for a bundle that passes
    /// [`MapBundle::validate`]; retrying does not help.
    #[error("cannot serialise the map bundle")]
    Serialize(#[source] serde_json::Error),
}

/// Where a bundle came from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// When the bundle was made, RFC 3339 in UTC (`2025-01-31T12:00:00Z`), supplied by
    /// the caller (this crate has no clock).
    pub created_at: String,
    /// The tool and version that made it, e.g. `waymark 0.1.0`.
    pub tool_version: String,
    /// What the map was made from, e.g. `demo building` or the `map.yaml` path.
    pub source: String,
    /// Free remarks.
    #[serde(default)]
    pub notes: Vec<String>,
}

/// Everything navigation needs about one building floor (format in the module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MapBundle {
    /// The format version, [`FORMAT_VERSION`] for bundles made by this build.
    pub format_version: u32,
    /// Where the bundle came from.
    pub provenance: Provenance,
    /// The occupancy grid (ROS conventions).
    #[serde(with = "grid_wire")]
    pub grid: OccupancyGrid,
    /// The path graph.
    pub graph: PathGraph,
    /// The named places.
    pub destinations: Vec<Destination>,
    /// The marker database.
    pub markers: MarkerDb,
    /// The marker placement plan, when the bundle was prepared with one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub placement: Option<PlacementRecord>,
}

/// The marker placement plan kept in a bundle: how the cuboids were placed, which marker
/// serves each path point, and the hand-over audit. Cuboid ids in the association and the
/// audit are those of the bundle's [`MarkerDb`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlacementRecord {
    /// The algorithm that placed the cuboids (equals `placement.algorithm`).
    pub algorithm: Algorithm,
    /// The tracking range the plan was made for, metres (equals `placement.range_m`).
    pub range_m: f64,
    /// The placement itself.
    pub placement: Placement,
    /// Path points → markers, for the bundle's graph and marker database.
    pub association: Association,
    /// The hand-over audit along the bundle's graph edges.
    pub audit: AuditReport,
}

impl PlacementRecord {
    /// A record of a placement, its association and its audit.
    pub fn new(placement: Placement, association: Association, audit: AuditReport) -> Self {
        Self {
            algorithm: placement.algorithm,
            range_m: placement.range_m,
            placement,
            association,
            audit,
        }
    }
}

#[derive(Deserialize)]
struct VersionProbe {
    format_version: u32,
}

impl MapBundle {
    /// A bundle of the current [`FORMAT_VERSION`].
    pub fn new(
        provenance: Provenance,
        grid: OccupancyGrid,
        graph: PathGraph,
        destinations: Vec<Destination>,
        markers: MarkerDb,
    ) -> Self {
        Self {
            format_version: FORMAT_VERSION,
            provenance,
            grid,
            graph,
            destinations,
            markers,
            placement: None,
        }
    }

    /// The bundle with a placement plan.
    pub fn with_placement(mut self, placement: PlacementRecord) -> Self {
        self.placement = Some(placement);
        self
    }

    /// Validates the bundle, then serialises it as compact JSON.
    pub fn to_json_bytes(&self) -> Result<Vec<u8>, BundleError> {
        self.validate()?;
        serde_json::to_vec(self).map_err(BundleError::Serialize)
    }

    /// Reads a bundle, checks its version first and validates it. Never panics.
    pub fn from_json_bytes(bytes: &[u8]) -> Result<MapBundle, BundleError> {
        let probe: VersionProbe = serde_json::from_slice(bytes).map_err(BundleError::Corrupt)?;
        check_version(probe.format_version)?;
        let bundle: MapBundle = serde_json::from_slice(bytes).map_err(BundleError::Corrupt)?;
        bundle.validate()?;
        Ok(bundle)
    }

    /// Checks the invariants every user of a bundle relies on: a supported version; grid
    /// data of `width × height` values in `-1..=100` with a positive resolution and a
    /// finite origin; graph edges between existing nodes, node components below
    /// `component_count`, finite coordinates, lengths and clearances; unique non-empty
    /// destination ids with finite positions and existing nearest markers; unique cuboid
    /// and ArUco ids, finite marker poses and a positive marker length; and, with a
    /// placement plan, its consistency with the graph and the markers (see
    /// [`PlacementRecord`]): one association entry per graph node and per polyline
    /// point, every cuboid id it names in the marker database, audit gaps on existing
    /// edges, finite numbers throughout.
    pub fn validate(&self) -> Result<(), BundleError> {
        check_version(self.format_version)?;
        let invalid = BundleError::Invalid;
        crate::ros::check_grid(&self.grid).map_err(|e| invalid(format!("grid: {e}")))?;

        let g = &self.graph;
        for (i, n) in g.nodes.iter().enumerate() {
            if !(finite2(n.position.x, n.position.y) && n.clearance_m.is_finite()) {
                return Err(invalid(format!(
                    "graph node {i} has a non-finite coordinate"
                )));
            }
            if n.component >= g.component_count {
                return Err(invalid(format!(
                    "graph node {i} is in component {}, but there are {} components",
                    n.component, g.component_count
                )));
            }
        }
        for (i, e) in g.edges.iter().enumerate() {
            if e.from >= g.nodes.len() || e.to >= g.nodes.len() {
                return Err(invalid(format!(
                    "graph edge {i} joins nodes {} and {}, but there are {} nodes",
                    e.from,
                    e.to,
                    g.nodes.len()
                )));
            }
            if !(e.length_m.is_finite()
                && e.min_clearance_m.is_finite()
                && e.polyline.iter().all(|p| finite2(p.x, p.y)))
            {
                return Err(invalid(format!("graph edge {i} has a non-finite value")));
            }
        }

        let cuboid_ids: HashSet<u32> = self.markers.cuboids.iter().map(|c| c.id).collect();
        let mut ids = HashSet::new();
        for d in &self.destinations {
            if d.id.is_empty() {
                return Err(invalid(format!("destination `{}` has an empty id", d.name)));
            }
            if !ids.insert(d.id.as_str()) {
                return Err(invalid(format!(
                    "destination id `{}` appears more than once",
                    d.id
                )));
            }
            let approach_ok = d.approach.is_none_or(|a| finite2(a.x, a.y));
            if !(finite2(d.position.x, d.position.y) && approach_ok) {
                return Err(invalid(format!(
                    "destination `{}` has a non-finite position",
                    d.id
                )));
            }
            if let Some(m) = d.nearest_marker
                && !cuboid_ids.contains(&m)
            {
                return Err(invalid(format!(
                    "destination `{}` names nearest marker {m}, which is not in the marker database",
                    d.id
                )));
            }
        }

        let m = &self.markers;
        let length_ok = m.marker_length_m.is_finite() && m.marker_length_m > 0.0;
        if !m.cuboids.is_empty() && !length_ok {
            return Err(invalid(format!(
                "marker length {} m is not positive",
                m.marker_length_m
            )));
        }
        if cuboid_ids.len() != m.cuboids.len() {
            let mut seen = HashSet::new();
            let dup = m.cuboids.iter().find(|c| !seen.insert(c.id)).map(|c| c.id);
            return Err(invalid(format!(
                "cuboid id {} appears more than once",
                dup.unwrap_or_default()
            )));
        }
        let mut aruco = HashSet::new();
        let reuse = m.id_reuse_separation_m;
        if let Some(d) = reuse
            && !(d.is_finite() && d > 0.0)
        {
            return Err(invalid(format!(
                "id_reuse_separation_m {d} is not a positive distance"
            )));
        }
        for c in &m.cuboids {
            let p = c.position;
            let finite = p.x.is_finite()
                && p.y.is_finite()
                && p.z.is_finite()
                && c.half_depth_m.is_finite()
                && c.faces.iter().all(|f| f.normal_yaw_rad.is_finite());
            if !finite {
                return Err(invalid(format!("cuboid {} has a non-finite value", c.id)));
            }
            for f in &c.faces {
                if reuse.is_none() && !aruco.insert(f.aruco_id) {
                    return Err(invalid(format!(
                        "ArUco id {} appears on more than one face",
                        f.aruco_id
                    )));
                }
            }
        }
        if let Some(d) = reuse {
            // Faces sharing an id: on one cuboid never, on two cuboids only far apart.
            let mut by_id: std::collections::HashMap<u32, Vec<(u32, nalgebra::Point2<f64>)>> =
                std::collections::HashMap::new();
            for c in &m.cuboids {
                for f in &c.faces {
                    let others = by_id.entry(f.aruco_id).or_default();
                    if let Some((other, _)) = others
                        .iter()
                        .find(|(id, p)| *id == c.id || (p - c.floor_position()).norm() < d - 1e-9)
                    {
                        return Err(invalid(format!(
                            "ArUco id {} is on cuboids {other} and {} closer than {d} m",
                            f.aruco_id, c.id
                        )));
                    }
                    others.push((c.id, c.floor_position()));
                }
            }
        }
        if let Some(p) = &self.placement {
            check_placement(p, g, &cuboid_ids).map_err(|e| invalid(format!("placement: {e}")))?;
        }
        Ok(())
    }
}

/// The consistency of a placement plan with the bundle's graph and cuboid ids.
fn check_placement(
    p: &PlacementRecord,
    g: &PathGraph,
    cuboid_ids: &HashSet<u32>,
) -> Result<(), String> {
    let pl = &p.placement;
    if !(p.range_m.is_finite() && p.range_m > 0.0) {
        return Err(format!("range {} m is not positive", p.range_m));
    }
    if p.algorithm != pl.algorithm || p.range_m != pl.range_m {
        return Err(format!(
            "the record says {:?} at {} m but the placement was made by {:?} at {} m",
            p.algorithm, p.range_m, pl.algorithm, pl.range_m
        ));
    }
    if let Some(i) = pl
        .markers
        .iter()
        .position(|c| !(finite2(c.position.x, c.position.y) && c.clearance_m.is_finite()))
    {
        return Err(format!("marker {i} has a non-finite value"));
    }
    if pl.uncoverable.iter().any(|q| !finite2(q.x, q.y)) {
        return Err("an uncoverable point is not finite".into());
    }
    if pl.covered_cells > pl.coverable_cells {
        return Err(format!(
            "{} cells covered of only {} coverable",
            pl.covered_cells, pl.coverable_cells
        ));
    }
    if let Some(lb) = &pl.lower_bound
        && !lb.lp_value.is_finite()
    {
        return Err("the lower bound's LP value is not finite".into());
    }

    let a = &p.association;
    if a.nodes.len() != g.nodes.len() {
        return Err(format!(
            "the association has {} nodes, the graph {}",
            a.nodes.len(),
            g.nodes.len()
        ));
    }
    if a.edge_points.len() != g.edges.len() {
        return Err(format!(
            "the association has {} edges, the graph {}",
            a.edge_points.len(),
            g.edges.len()
        ));
    }
    for (i, (pts, e)) in a.edge_points.iter().zip(&g.edges).enumerate() {
        if pts.len() != e.polyline.len() {
            return Err(format!(
                "the association has {} points on edge {i}, its polyline {}",
                pts.len(),
                e.polyline.len()
            ));
        }
    }
    let named = a
        .nodes
        .iter()
        .chain(a.edge_points.iter().flatten())
        .flatten();
    if let Some(m) = named.copied().find(|m| !cuboid_ids.contains(m)) {
        return Err(format!(
            "the association names marker {m}, which is not in the marker database"
        ));
    }
    if a.uncovered_points.iter().any(|q| !finite2(q.x, q.y)) {
        return Err("an uncovered point is not finite".into());
    }

    let au = &p.audit;
    if !au.handover_margin_m.is_finite() {
        return Err("the audit's hand-over margin is not finite".into());
    }
    if au.checked_edges > g.edges.len() {
        return Err(format!(
            "the audit checked {} edges of {}",
            au.checked_edges,
            g.edges.len()
        ));
    }
    for (i, gap) in au.failures.iter().enumerate() {
        if gap.edge >= g.edges.len() {
            return Err(format!(
                "audit gap {i} is on edge {}, but there are {} edges",
                gap.edge,
                g.edges.len()
            ));
        }
        let overlap_ok = match gap.kind {
            GapKind::ShortOverlap { overlap_m } => overlap_m.is_finite(),
            GapKind::Uncovered => true,
        };
        if !(finite2(gap.at.x, gap.at.y)
            && gap.from_m.is_finite()
            && gap.to_m.is_finite()
            && overlap_ok
            && gap.suggestion.is_none_or(|q| finite2(q.x, q.y)))
        {
            return Err(format!("audit gap {i} has a non-finite value"));
        }
        if let Some(m) = [gap.before, gap.after]
            .into_iter()
            .flatten()
            .find(|m| !cuboid_ids.contains(m))
        {
            return Err(format!(
                "audit gap {i} names marker {m}, which is not in the marker database"
            ));
        }
    }
    Ok(())
}

fn finite2(x: f64, y: f64) -> bool {
    x.is_finite() && y.is_finite()
}

fn check_version(found: u32) -> Result<(), BundleError> {
    if (1..=FORMAT_VERSION).contains(&found) {
        Ok(())
    } else {
        Err(BundleError::UnsupportedVersion {
            found,
            supported: FORMAT_VERSION,
        })
    }
}

/// Serde for the grid with its cells encoded as a base64 string (see the module docs).
mod grid_wire {
    use serde::de::Error as _;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    use crate::grid::OccupancyGrid;
    use crate::ros::MAX_CELLS;

    #[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
    #[serde(rename_all = "snake_case")]
    pub(super) enum Encoding {
        Base64,
        RleBase64,
    }

    #[derive(Serialize)]
    struct WireRef<'a> {
        width: usize,
        height: usize,
        resolution: f64,
        origin: &'a [f64; 3],
        encoding: Encoding,
        data: String,
    }

    #[derive(Deserialize)]
    struct Wire {
        width: usize,
        height: usize,
        resolution: f64,
        origin: [f64; 3],
        encoding: Encoding,
        data: String,
    }

    pub(super) fn serialize<S: Serializer>(g: &OccupancyGrid, s: S) -> Result<S::Ok, S::Error> {
        let (encoding, data) = encode(&g.data);
        WireRef {
            width: g.width,
            height: g.height,
            resolution: g.resolution,
            origin: &g.origin,
            encoding,
            data,
        }
        .serialize(s)
    }

    pub(super) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<OccupancyGrid, D::Error> {
        let w = Wire::deserialize(d)?;
        let cells = w
            .width
            .checked_mul(w.height)
            .filter(|&c| c <= MAX_CELLS)
            .ok_or_else(|| {
                D::Error::custom(format!(
                    "grid of {} × {} cells is larger than {MAX_CELLS} cells",
                    w.width, w.height
                ))
            })?;
        let data = decode(w.encoding, w.data.as_bytes(), cells).map_err(D::Error::custom)?;
        Ok(OccupancyGrid {
            width: w.width,
            height: w.height,
            resolution: w.resolution,
            origin: w.origin,
            data,
        })
    }

    /// The shorter of the two encodings of the cells.
    pub(super) fn encode(data: &[i8]) -> (Encoding, String) {
        let rle = rle_encode(data);
        if rle.len() < data.len() {
            (Encoding::RleBase64, b64_encode(&rle))
        } else {
            let raw: Vec<u8> = data.iter().map(|&v| v as u8).collect();
            (Encoding::Base64, b64_encode(&raw))
        }
    }

    /// Decodes exactly `cells` cells.
    pub(super) fn decode(enc: Encoding, text: &[u8], cells: usize) -> Result<Vec<i8>, String> {
        let bytes = b64_decode(text)?;
        match enc {
            Encoding::Base64 if bytes.len() == cells => {
                Ok(bytes.into_iter().map(|b| b as i8).collect())
            }
            Encoding::Base64 => Err(format!(
                "grid data holds {} cells, not width × height = {cells}",
                bytes.len()
            )),
            Encoding::RleBase64 => rle_decode(&bytes, cells),
        }
    }

    fn rle_encode(data: &[i8]) -> Vec<u8> {
        let mut out = Vec::new();
        let mut i = 0;
        while i < data.len() {
            let v = data[i];
            let run = data[i..].iter().take_while(|&&x| x == v).count();
            let mut n = run as u64;
            loop {
                let byte = (n & 0x7f) as u8;
                n >>= 7;
                if n == 0 {
                    out.push(byte);
                    break;
                }
                out.push(byte | 0x80);
            }
            out.push(v as u8);
            i += run;
        }
        out
    }

    fn rle_decode(bytes: &[u8], cells: usize) -> Result<Vec<i8>, String> {
        let mut out: Vec<i8> = Vec::with_capacity(cells.min(1 << 24));
        let mut i = 0;
        while i < bytes.len() {
            let mut run: u64 = 0;
            let mut shift = 0;
            loop {
                let b = *bytes.get(i).ok_or("grid data ends inside a run")?;
                i += 1;
                if shift > 63 || (shift == 63 && b & 0x7e != 0) {
                    return Err("grid data has a run count that overflows".into());
                }
                run |= u64::from(b & 0x7f) << shift;
                shift += 7;
                if b & 0x80 == 0 {
                    break;
                }
            }
            let v = *bytes.get(i).ok_or("grid data ends before a run's value")? as i8;
            i += 1;
            let left = (cells - out.len()) as u64;
            if run == 0 || run > left {
                return Err(format!(
                    "grid data has a run of {run} cells where {left} remain (width × height = {cells})"
                ));
            }
            out.resize(out.len() + run as usize, v);
        }
        if out.len() != cells {
            return Err(format!(
                "grid data holds {} cells, not width × height = {cells}",
                out.len()
            ));
        }
        Ok(out)
    }

    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

    const INVALID: u8 = 0xff;

    const DECODE: [u8; 256] = {
        let mut t = [INVALID; 256];
        let mut i = 0;
        while i < 64 {
            t[ALPHABET[i] as usize] = i as u8;
            i += 1;
        }
        t
    };

    pub(super) fn b64_encode(bytes: &[u8]) -> String {
        let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
        for chunk in bytes.chunks(3) {
            let b1 = chunk.get(1).copied().unwrap_or(0);
            let b2 = chunk.get(2).copied().unwrap_or(0);
            let n = u32::from(chunk[0]) << 16 | u32::from(b1) << 8 | u32::from(b2);
            let sym = |shift: u32| char::from(ALPHABET[((n >> shift) & 63) as usize]);
            out.push(sym(18));
            out.push(sym(12));
            out.push(if chunk.len() > 1 { sym(6) } else { '=' });
            out.push(if chunk.len() > 2 { sym(0) } else { '=' });
        }
        out
    }

    pub(super) fn b64_decode(text: &[u8]) -> Result<Vec<u8>, String> {
        if !text.len().is_multiple_of(4) {
            return Err(format!(
                "grid data is not base64: its length {} is not a multiple of 4",
                text.len()
            ));
        }
        let quads = text.len() / 4;
        let mut out = Vec::with_capacity(quads * 3);
        for (q, chunk) in text.chunks_exact(4).enumerate() {
            let pad = if q + 1 == quads {
                chunk.iter().rev().take_while(|&&b| b == b'=').count()
            } else {
                0
            };
            if pad > 2 {
                return Err("grid data is not base64: too much padding".into());
            }
            let mut n: u32 = 0;
            for (j, &b) in chunk.iter().enumerate() {
                let v = if j >= 4 - pad {
                    0
                } else {
                    DECODE[usize::from(b)]
                };
                if v == INVALID {
                    return Err(format!(
                        "grid data is not base64: byte {:?} at {}",
                        char::from(b),
                        q * 4 + j
                    ));
                }
                n = n << 6 | u32::from(v);
            }
            out.push((n >> 16) as u8);
            if pad < 2 {
                out.push((n >> 8) as u8);
            }
            if pad < 1 {
                out.push(n as u8);
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::grid_wire::{Encoding, b64_decode, b64_encode, decode, encode};
    use super::*;
    use crate::destination::Category;
    use crate::graph::{GraphEdge, GraphNode, NodeKind};
    use crate::markers::{Cuboid, Face};
    use nalgebra::{Point2, Point3};
    use proptest::prelude::*;

    fn sample() -> MapBundle {
        let mut grid = OccupancyGrid::new(40, 30, 0.05, [-1.25, 3.5], 0);
        grid.origin[2] = 0.1;
        for x in 0..40 {
            grid.set((x, 0), 100);
            grid.set((x, 29), 100);
        }
        for y in 10..20 {
            grid.set((7, y), -1);
            grid.set((8, y), 50);
        }
        let nodes = vec![
            GraphNode {
                position: Point2::new(0.1, 0.2),
                clearance_m: 0.4,
                kind: NodeKind::End,
                component: 0,
            },
            GraphNode {
                position: Point2::new(1.0 / 3.0, 0.7),
                clearance_m: 0.55,
                kind: NodeKind::Junction,
                component: 0,
            },
        ];
        let edges = vec![GraphEdge {
            from: 0,
            to: 1,
            polyline: vec![Point2::new(0.1, 0.2), Point2::new(1.0 / 3.0, 0.7)],
            length_m: 0.55,
            min_clearance_m: 0.4,
        }];
        let graph = PathGraph {
            nodes,
            edges,
            component_count: 1,
        };
        let destinations = vec![
            Destination {
                id: "room-104".into(),
                name: "Room 104".into(),
                aliases: vec!["lab".into()],
                category: Category::Room,
                position: Point2::new(0.9, 0.6),
                approach: Some(Point2::new(0.8, 0.6)),
                pronunciation: None,
                description: Some("The lab.".into()),
                nearest_marker: Some(3),
            },
            Destination {
                id: "wc".into(),
                name: "Restroom".into(),
                aliases: vec![],
                category: Category::Restroom,
                position: Point2::new(0.2, 0.3),
                approach: None,
                pronunciation: Some("rest room".into()),
                description: None,
                nearest_marker: None,
            },
        ];
        let markers = MarkerDb {
            id_reuse_separation_m: None,
            dictionary: "DICT_4X4_50".into(),
            marker_length_m: 0.2,
            cuboids: vec![Cuboid {
                id: 3,
                position: Point3::new(0.5, 0.5, 2.1),
                half_depth_m: 0.1,
                faces: vec![
                    Face {
                        aruco_id: 12,
                        normal_yaw_rad: 0.0,
                    },
                    Face {
                        aruco_id: 13,
                        normal_yaw_rad: std::f64::consts::FRAC_PI_2,
                    },
                ],
            }],
        };
        MapBundle::new(
            Provenance {
                created_at: "2025-01-31T12:00:00Z".into(),
                tool_version: "waymark 0.1.0".into(),
                source: "demo building".into(),
                notes: vec!["test".into()],
            },
            grid,
            graph,
            destinations,
            markers,
        )
    }

    fn with_plan() -> MapBundle {
        use crate::placement::audit::HandoverGap;
        use crate::placement::{Candidate, LowerBound};
        let placement = Placement {
            algorithm: Algorithm::Better,
            range_m: 4.25,
            markers: vec![Candidate {
                cell: (12, 8),
                position: Point2::new(0.5, 0.5),
                clearance_m: 0.35,
            }],
            coverable_cells: 900,
            covered_cells: 900,
            uncoverable: vec![Point2::new(-1.2, 3.55)],
            lower_bound: Some(LowerBound {
                markers: 1,
                optimal: true,
                lp_value: 1.0,
            }),
        };
        let association = Association {
            edge_points: vec![vec![Some(3), None]],
            nodes: vec![Some(3), None],
            uncovered_points: vec![Point2::new(1.0 / 3.0, 0.7)],
        };
        let audit = AuditReport {
            failures: vec![HandoverGap {
                edge: 0,
                at: Point2::new(0.3, 0.6),
                from_m: 0.4,
                to_m: 0.55,
                kind: GapKind::ShortOverlap { overlap_m: 0.1 },
                before: Some(3),
                after: None,
                suggestion: Some(Point2::new(0.3, 0.65)),
            }],
            checked_edges: 1,
            checked_points: 12,
            handover_margin_m: 0.5,
        };
        sample().with_placement(PlacementRecord::new(placement, association, audit))
    }

    #[test]
    fn placement_plan_round_trips_and_is_optional() {
        let b = with_plan();
        let bytes = b.to_json_bytes().unwrap();
        assert_eq!(MapBundle::from_json_bytes(&bytes).unwrap(), b);
        let v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
        assert_eq!(v["format_version"], 1);
        assert_eq!(v["placement"]["algorithm"], "better");
        assert_eq!(
            v["placement"]["association"]["edge_points"][0][1],
            serde_json::Value::Null
        );
        assert_eq!(
            v["placement"]["audit"]["failures"][0]["kind"]["short_overlap"]["overlap_m"],
            0.1
        );
        // A bundle without a plan writes no `placement` key, and version-1 bundles
        // written before the key existed (or with `null`) still load.
        let plain = sample().to_json_bytes().unwrap();
        let mut v: serde_json::Value = serde_json::from_slice(&plain).unwrap();
        assert!(v.get("placement").is_none());
        assert_eq!(MapBundle::from_json_bytes(&plain).unwrap().placement, None);
        v["placement"] = serde_json::Value::Null;
        let back = MapBundle::from_json_bytes(&serde_json::to_vec(&v).unwrap()).unwrap();
        assert_eq!(back, sample());
    }

    #[test]
    fn placement_plan_is_validated() {
        fn plan(b: &mut MapBundle) -> &mut PlacementRecord {
            b.placement.as_mut().unwrap()
        }
        let mut b = with_plan();
        plan(&mut b).association.nodes[1] = Some(42);
        assert!(invalid_message(&b).contains("marker 42"));
        let mut b = with_plan();
        plan(&mut b).association.edge_points[0].push(None);
        assert!(invalid_message(&b).contains("edge 0"));
        let mut b = with_plan();
        plan(&mut b).association.nodes.pop();
        assert!(invalid_message(&b).contains("nodes"));
        let mut b = with_plan();
        plan(&mut b).audit.failures[0].edge = 5;
        assert!(invalid_message(&b).contains("edge 5"));
        let mut b = with_plan();
        plan(&mut b).audit.failures[0].after = Some(8);
        assert!(invalid_message(&b).contains("marker 8"));
        let mut b = with_plan();
        plan(&mut b).audit.failures[0].suggestion = Some(Point2::new(f64::NAN, 0.0));
        assert!(invalid_message(&b).contains("non-finite"));
        let mut b = with_plan();
        plan(&mut b).range_m = 3.0;
        assert!(invalid_message(&b).contains("placement"));
        let mut b = with_plan();
        plan(&mut b).placement.covered_cells = 901;
        assert!(invalid_message(&b).contains("901"));
        assert!(b.to_json_bytes().is_err());
        // The same on the wire.
        let mut v: serde_json::Value =
            serde_json::from_slice(&with_plan().to_json_bytes().unwrap()).unwrap();
        v["placement"]["association"]["nodes"][0] = 77.into();
        assert!(matches!(
            MapBundle::from_json_bytes(&serde_json::to_vec(&v).unwrap()),
            Err(BundleError::Invalid(m)) if m.contains("marker 77")
        ));
    }

    fn invalid_message(b: &MapBundle) -> String {
        match b.validate() {
            Err(BundleError::Invalid(m)) => m,
            other => panic!("expected Invalid, got {other:?}"),
        }
    }

    #[test]
    fn round_trip_is_exact() {
        let b = sample();
        let bytes = b.to_json_bytes().unwrap();
        assert_eq!(MapBundle::from_json_bytes(&bytes).unwrap(), b);
        let v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
        assert_eq!(v["format_version"], 1);
        assert_eq!(v["grid"]["encoding"], "rle_base64");
        assert!(v["grid"]["data"].is_string());
    }

    #[test]
    fn truncated_bytes_are_corrupt() {
        let bytes = sample().to_json_bytes().unwrap();
        for len in [0, 1, bytes.len() / 3, bytes.len() / 2, bytes.len() - 1] {
            let r = MapBundle::from_json_bytes(&bytes[..len]);
            assert!(matches!(r, Err(BundleError::Corrupt(_))), "{len}: {r:?}");
        }
    }

    #[test]
    fn flipped_bytes_never_panic_and_mostly_fail() {
        let bytes = sample().to_json_bytes().unwrap();
        let mut failures = 0;
        for i in 0..bytes.len() {
            let mut b = bytes.clone();
            b[i] ^= 0x5a;
            if MapBundle::from_json_bytes(&b).is_err() {
                failures += 1;
            }
        }
        assert!(failures > bytes.len() / 2, "{failures} of {}", bytes.len());
        let mut b = bytes.clone();
        b[0] ^= 0x01;
        assert!(matches!(
            MapBundle::from_json_bytes(&b),
            Err(BundleError::Corrupt(_))
        ));
    }

    #[test]
    fn newer_version_is_rejected_with_both_versions() {
        let mut v: serde_json::Value =
            serde_json::from_slice(&sample().to_json_bytes().unwrap()).unwrap();
        v["format_version"] = 2.into();
        // A newer writer may also change other keys: the version is checked first.
        v["grid"] = "something new".into();
        let e = MapBundle::from_json_bytes(&serde_json::to_vec(&v).unwrap()).unwrap_err();
        assert!(matches!(
            e,
            BundleError::UnsupportedVersion {
                found: 2,
                supported: 1
            }
        ));
        let msg = e.to_string();
        assert!(msg.contains("version 2") && msg.contains("1 to 1"), "{msg}");
        v["format_version"] = 0.into();
        assert!(matches!(
            MapBundle::from_json_bytes(&serde_json::to_vec(&v).unwrap()),
            Err(BundleError::UnsupportedVersion { found: 0, .. })
        ));
        let mut b = sample();
        b.format_version = 9;
        assert!(matches!(
            b.to_json_bytes(),
            Err(BundleError::UnsupportedVersion { found: 9, .. })
        ));
    }

    #[test]
    fn inconsistent_grid_length() {
        let mut b = sample();
        b.grid.data.pop();
        assert!(invalid_message(&b).contains("width × height"));
        assert!(b.to_json_bytes().is_err());
        // The same on the wire: claim a taller grid than the data holds.
        let mut v: serde_json::Value =
            serde_json::from_slice(&sample().to_json_bytes().unwrap()).unwrap();
        v["grid"]["height"] = 31.into();
        let r = MapBundle::from_json_bytes(&serde_json::to_vec(&v).unwrap());
        assert!(matches!(r, Err(BundleError::Corrupt(_))), "{r:?}");
        v["grid"]["height"] = 4_000_000_000u64.into();
        let r = MapBundle::from_json_bytes(&serde_json::to_vec(&v).unwrap());
        assert!(matches!(r, Err(BundleError::Corrupt(_))), "{r:?}");
    }

    #[test]
    fn duplicate_destination_id() {
        let mut b = sample();
        b.destinations[1].id = "room-104".into();
        assert!(invalid_message(&b).contains("`room-104` appears more than once"));
        assert!(b.to_json_bytes().is_err());
    }

    #[test]
    fn other_inconsistencies() {
        let mut b = sample();
        b.graph.edges[0].to = 2;
        assert!(invalid_message(&b).contains("edge 0"));
        let mut b = sample();
        b.graph.nodes[1].position.x = f64::NAN;
        assert!(invalid_message(&b).contains("non-finite"));
        let mut b = sample();
        b.graph.nodes[1].component = 1;
        assert!(invalid_message(&b).contains("component"));
        let mut b = sample();
        b.destinations[0].nearest_marker = Some(99);
        assert!(invalid_message(&b).contains("99"));
        let mut b = sample();
        b.destinations[0].approach = Some(Point2::new(f64::INFINITY, 0.0));
        assert!(invalid_message(&b).contains("room-104"));
        let mut b = sample();
        b.markers.cuboids[0].faces[1].aruco_id = 12;
        assert!(invalid_message(&b).contains("ArUco id 12"));
        let mut b = sample();
        let c = b.markers.cuboids[0].clone();
        b.markers.cuboids.push(c);
        assert!(invalid_message(&b).contains("cuboid id 3"));
        let mut b = sample();
        b.grid.data[0] = 101;
        assert!(invalid_message(&b).contains("101"));
        let mut b = sample();
        b.grid.resolution = 0.0;
        assert!(invalid_message(&b).contains("resolution"));
    }

    #[test]
    fn large_map_stays_small() {
        // 21 000 m² at 5 cm: 8.4 M cells, with walls every 4 m and unknown outside.
        let (w, h) = (4200, 2000);
        let mut g = OccupancyGrid::new(w, h, 0.05, [0.0, 0.0], 0);
        for y in 0..h {
            for x in 0..w {
                let v = if x < 50 || y < 50 {
                    -1
                } else if x % 80 == 0 || y % 80 == 0 {
                    100
                } else {
                    0
                };
                g.data[y * w + x] = v;
            }
        }
        let mut b = sample();
        b.grid = g;
        let bytes = b.to_json_bytes().unwrap();
        assert!(bytes.len() < 1_000_000, "{} bytes", bytes.len());
        assert_eq!(MapBundle::from_json_bytes(&bytes).unwrap(), b);
    }

    #[test]
    fn base64_matches_rfc4648_vectors() {
        for (raw, enc) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(b64_encode(raw.as_bytes()), enc);
            assert_eq!(b64_decode(enc.as_bytes()).unwrap(), raw.as_bytes());
        }
        for bad in ["Zg=", "Z===", "Zm9v====", "Zg==Zg==", "Zm9*"] {
            assert!(b64_decode(bad.as_bytes()).is_err(), "{bad}");
        }
    }

    #[test]
    fn noise_uses_plain_base64() {
        let data: Vec<i8> = (0..1000).map(|i| ((i * 37) % 101) as i8).collect();
        let (enc, text) = encode(&data);
        assert_eq!(enc, Encoding::Base64);
        assert_eq!(decode(enc, text.as_bytes(), 1000).unwrap(), data);
        assert!(decode(enc, text.as_bytes(), 999).is_err());
    }

    proptest! {
        #[test]
        fn cells_round_trip(data in proptest::collection::vec(
            prop_oneof![Just(-1i8), Just(0i8), Just(100i8), -1i8..=100], 0..2000)) {
            let (enc, text) = encode(&data);
            prop_assert_eq!(decode(enc, text.as_bytes(), data.len()).unwrap(), data);
        }

        #[test]
        fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
            let _ = MapBundle::from_json_bytes(&bytes);
            let _ = decode(Encoding::RleBase64, &bytes, 1000);
            let _ = decode(Encoding::Base64, &bytes, 10);
        }

        #[test]
        fn random_grid_data_strings_never_panic(data in "[A-Za-z0-9+/=]{0,64}", h in 0usize..50) {
            let mut v: serde_json::Value =
                serde_json::from_slice(&sample().to_json_bytes().unwrap()).unwrap();
            v["grid"]["data"] = data.into();
            v["grid"]["height"] = h.into();
            let _ = MapBundle::from_json_bytes(&serde_json::to_vec(&v).unwrap());
        }

        #[test]
        fn floats_round_trip(x in any::<f64>().prop_filter("finite", |v| v.is_finite()),
                             r in 1e-6f64..10.0) {
            let mut b = sample();
            b.graph.nodes[0].position.x = x;
            b.grid.resolution = r;
            b.grid.origin[0] = x;
            let back = MapBundle::from_json_bytes(&b.to_json_bytes().unwrap()).unwrap();
            prop_assert_eq!(back, b);
        }
    }
}
