//! The Voronoi skeleton of free space, and the path graph traced from it.
//!
//! # Skeleton
//! [`skeletonize`] thins the walkable space (free cells whose clearance is at least
//! [`SkeletonConfig::min_clearance_m`]) by *distance-ordered homotopic thinning*, after
//! Pudney (1998) as used by Wang et al. (2013): cells are visited in increasing clearance
//! (a bucket queue keyed by the exact squared EDT), and a cell is deleted when it is a
//! *simple point* (8-connected foreground, 4-connected background: deleting it changes
//! neither the number of components nor the number of holes) and not an *anchor*. When a
//! cell is deleted its neighbours already visited are visited again, so cells that become
//! simple later still go.
//!
//! Anchors are the ridge cells of the EDT, i.e. centres of maximal discs with a
//! tolerance: a cell `p` with distance `d(p)` (cells) is an anchor when
//! 1. `d(p) + |pq| − d(q) ≥ anchor_tolerance_cells` for each of its 8 neighbours `q` (no
//!    neighbour's disc nearly contains `p`'s; this drops the weak medial-axis branches
//!    that run into the corners of rooms and the noise of discrete walls), and
//! 2. along one of the four lines through `p` it is at least as far from obstacles as
//!    both neighbours.
//!
//! Where the ridge is a plateau two cells wide (a corridor an even number of cells wide)
//! both rows are anchors; there an anchor may go too, when it is simple, not the end of a
//! line, and has an anchor neighbour at the same distance, so one row stays.
//!
//! The result is topology preserving (one skeleton component per walkable component,
//! one loop per pillar), centred, and — after a last pass that removes redundant
//! "staircase" cells — one cell wide and 8-connected. Walkable components smaller than
//! [`SkeletonConfig::min_component_area_m2`] are skipped and reported
//! ([`Skeleton::skipped`], and a `tracing` message).
//!
//! # Graph
//! [`build_graph`] puts nodes at junctions (skeleton cells with three or more skeleton
//! neighbours, adjacent ones clustered into one node) and at ends (one neighbour), and
//! traces the cell chains between them into edges; a skeleton cycle without a junction
//! gets a [`NodeKind::Loop`] node. Spurs — edges from a junction to a dead end shorter
//! than [`SkeletonConfig::min_spur_m`] — are pruned, all of a junction's spurs at once
//! (keeping the longest if they are all it has), the degree-2 nodes left behind are
//! merged, and this repeats until nothing changes. Polylines are finally simplified with
//! Douglas–Peucker ([`SkeletonConfig::simplify_tolerance_cells`]), keeping a point
//! whenever the straight segment would leave free cells.

use std::collections::{HashSet, VecDeque};

use nalgebra::Point2;
use serde::{Deserialize, Serialize};

use crate::edt::{ClearanceMap, clearance_map};
use crate::graph::{GraphEdge, GraphNode, NodeKind, PathGraph, polyline_length};
use crate::grid::{OccupancyGrid, is_free_value};

/// Settings of the skeleton and the path graph.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SkeletonConfig {
    /// Dead-end edges from a junction shorter than this are pruned, metres.
    pub min_spur_m: f64,
    /// Cells with less clearance are not walkable (half a person's width), metres. The
    /// skeleton is that of the walkable space, so no graph point is closer to a wall.
    pub min_clearance_m: f64,
    /// Walkable components smaller than this are skipped (and reported), m².
    pub min_component_area_m2: f64,
    /// How much smaller than a neighbour's disc a cell's disc must be to be an anchor
    /// (a medial-axis cell that thinning keeps), cells. See the module docs.
    pub anchor_tolerance_cells: f64,
    /// Douglas–Peucker tolerance for edge polylines, cells; `0` keeps every cell centre.
    pub simplify_tolerance_cells: f64,
}

impl Default for SkeletonConfig {
    fn default() -> Self {
        Self {
            min_spur_m: 1.0,
            min_clearance_m: 0.25,
            min_component_area_m2: 0.5,
            anchor_tolerance_cells: 0.5,
            simplify_tolerance_cells: 0.5,
        }
    }
}

/// A walkable component that was too small to get a skeleton.
#[derive(Clone, Debug, PartialEq)]
pub struct SkippedComponent {
    /// Number of walkable cells.
    pub cells: usize,
    /// Walkable area, m².
    pub area_m2: f64,
    /// World position of the centroid of its cells.
    pub centroid: Point2<f64>,
}

/// The skeleton mask and what was left out of it.
#[derive(Clone, Debug, PartialEq)]
pub struct Skeleton {
    /// One flag per grid cell, row 0 at the bottom: true on the skeleton.
    pub mask: Vec<bool>,
    /// Walkable components smaller than [`SkeletonConfig::min_component_area_m2`].
    pub skipped: Vec<SkippedComponent>,
}

/// The skeleton of the walkable space of `grid` (see the module docs), as a mask of one
/// flag per cell, row 0 at the bottom. `clearance` must be the clearance map of `grid`
/// ([`clearance_map`]); on a size mismatch the mask is all false (and an error is logged).
pub fn skeletonize(
    grid: &OccupancyGrid,
    clearance: &ClearanceMap,
    cfg: &SkeletonConfig,
) -> Vec<bool> {
    skeletonize_report(grid, clearance, cfg).mask
}

/// Like [`skeletonize`], and also reports the skipped small components.
pub fn skeletonize_report(
    grid: &OccupancyGrid,
    clearance: &ClearanceMap,
    cfg: &SkeletonConfig,
) -> Skeleton {
    let (w, h) = (grid.width, grid.height);
    let n = w * h;
    let mut out = Skeleton {
        mask: vec![false; n],
        skipped: Vec::new(),
    };
    if n == 0 {
        return out;
    }
    if grid.data.len() != n || clearance.dist_m.len() != n || clearance.width != w {
        tracing::error!(
            grid = ?(w, h),
            clearance = ?(clearance.width, clearance.height),
            "skeletonize: the clearance map is not the grid's; no skeleton"
        );
        return out;
    }
    let pw = w + 2;
    let plen = pw * (h + 2);
    if plen > u32::MAX as usize {
        tracing::error!(cells = n, "skeletonize: grid too large (over 4 G cells)");
        return out;
    }
    let res = grid.resolution;
    let min_clear = cfg.min_clearance_m as f32 - 1e-6;

    // Padded arrays: distance in cells, squared-distance key, and the foreground state.
    let mut dcell = vec![0.0f32; plen];
    let mut key = vec![0u32; plen];
    let mut state = vec![BG; plen];
    let inv_res = (1.0 / res) as f32;
    for y in 0..h {
        let src = &clearance.dist_m[y * w..(y + 1) * w];
        let data = &grid.data[y * w..(y + 1) * w];
        let row = (y + 1) * pw + 1;
        let dst_d = &mut dcell[row..row + w];
        let dst_k = &mut key[row..row + w];
        let dst_s = &mut state[row..row + w];
        for x in 0..w {
            let d = src[x] * inv_res;
            dst_d[x] = d;
            dst_k[x] = (f64::from(d) * f64::from(d)).round() as u32;
            if is_free_value(data[x]) && src[x] >= min_clear && src[x] > 0.0 {
                dst_s[x] = FG;
            }
        }
    }

    // Small components.
    let min_cells = cfg.min_component_area_m2 / (res * res);
    remove_small_components(
        &mut state,
        pw,
        min_cells,
        |p| {
            let (x, y) = (p % pw - 1, p / pw - 1);
            grid.cell_center((x, y))
        },
        res,
        &mut out.skipped,
    );
    for s in &out.skipped {
        tracing::info!(
            cells = s.cells,
            area_m2 = s.area_m2,
            x = s.centroid.x,
            y = s.centroid.y,
            "skipping a small walkable component"
        );
    }

    mark_anchors(
        &mut state,
        &dcell,
        &key,
        pw,
        h,
        cfg.anchor_tolerance_cells as f32,
    );
    thin(&mut state, &key, pw);

    for y in 0..h {
        let row = (y + 1) * pw + 1;
        for (m, &s) in out.mask[y * w..(y + 1) * w]
            .iter_mut()
            .zip(&state[row..row + w])
        {
            *m = s != BG;
        }
    }
    out
}

/// Background cell.
const BG: u8 = 0;
/// Foreground cell that thinning may delete.
const FG: u8 = 1;
/// Foreground cell on a ridge of the EDT, that thinning keeps (but see `thin`).
const ANCHOR: u8 = 2;

/// Offsets `(dx, dy)` of the 8 neighbours, counter-clockwise from east: bit `k` of a
/// neighbourhood mask is neighbour `k`.
const NBR: [(i64, i64); 8] = [
    (1, 0),
    (1, 1),
    (0, 1),
    (-1, 1),
    (-1, 0),
    (-1, -1),
    (0, -1),
    (1, -1),
];

/// Padded-index offsets of the neighbours for a padded row width.
fn nbr_offsets(pw: usize) -> [isize; 8] {
    let pw = pw as isize;
    let mut o = [0isize; 8];
    for (k, &(dx, dy)) in NBR.iter().enumerate() {
        o[k] = dy as isize * pw + dx as isize;
    }
    o
}

#[inline]
fn at(p: usize, off: isize) -> usize {
    p.wrapping_add_signed(off)
}

/// True for the 256 neighbourhoods in which the centre cell is simple.
static SIMPLE: [bool; 256] = simple_table();

const fn simple_table() -> [bool; 256] {
    let mut t = [false; 256];
    let mut m = 0;
    while m < 256 {
        t[m] = components(m as u8, true) == 1 && components(m as u8, false) == 1;
        m += 1;
    }
    t
}

/// True when neighbour `k` of mask `m` is foreground (`fg`) or background (`!fg`).
const fn member(m: u8, k: usize, fg: bool) -> bool {
    ((m >> k) & 1 == 1) == fg
}

/// Number of 8-connected foreground components among the neighbours (`fg`), or of
/// 4-connected background components that touch a 4-neighbour of the centre (`!fg`).
const fn components(m: u8, fg: bool) -> u32 {
    let mut label = [0u8; 8];
    let mut count = 0;
    let mut start = 0;
    while start < 8 {
        if member(m, start, fg) && label[start] == 0 {
            count += 1;
            let mut touches_4 = start % 2 == 0;
            label[start] = 1;
            let mut stack = [0usize; 8];
            let mut top = 1;
            stack[0] = start;
            while top > 0 {
                top -= 1;
                let i = stack[top];
                let mut j = 0;
                while j < 8 {
                    if member(m, j, fg) && label[j] == 0 {
                        let dx = (NBR[i].0 - NBR[j].0).abs();
                        let dy = (NBR[i].1 - NBR[j].1).abs();
                        let adjacent = if fg { dx <= 1 && dy <= 1 } else { dx + dy == 1 };
                        if adjacent {
                            label[j] = 1;
                            if j % 2 == 0 {
                                touches_4 = true;
                            }
                            stack[top] = j;
                            top += 1;
                        }
                    }
                    j += 1;
                }
            }
            if !fg && !touches_4 {
                count -= 1;
            }
        }
        start += 1;
    }
    count
}

/// The neighbourhood mask of a padded cell.
#[inline]
fn nbr_mask(state: &[u8], p: usize, off: &[isize; 8]) -> u8 {
    let mut m = 0u8;
    for (k, &o) in off.iter().enumerate() {
        m |= u8::from(state[at(p, o)] != BG) << k;
    }
    m
}

/// Removes 8-connected foreground components of fewer than `min_cells` cells.
fn remove_small_components(
    state: &mut [u8],
    pw: usize,
    min_cells: f64,
    centre: impl Fn(usize) -> Point2<f64>,
    res: f64,
    skipped: &mut Vec<SkippedComponent>,
) {
    if min_cells <= 1.0 {
        // Every component has at least one cell.
        return;
    }
    let off = nbr_offsets(pw);
    const SEEN: u8 = 0x80;
    let mut stack = Vec::new();
    let mut members = Vec::new();
    for start in 0..state.len() {
        if state[start] != FG {
            continue;
        }
        members.clear();
        state[start] |= SEEN;
        stack.push(start);
        while let Some(p) = stack.pop() {
            members.push(p);
            for &o in &off {
                let q = at(p, o);
                if state[q] == FG {
                    state[q] |= SEEN;
                    stack.push(q);
                }
            }
        }
        if (members.len() as f64) < min_cells {
            let (mut sx, mut sy) = (0.0, 0.0);
            for &p in &members {
                let c = centre(p);
                sx += c.x;
                sy += c.y;
                state[p] = BG;
            }
            let k = members.len() as f64;
            skipped.push(SkippedComponent {
                cells: members.len(),
                area_m2: k * res * res,
                centroid: Point2::new(sx / k, sy / k),
            });
        }
    }
    for s in state.iter_mut() {
        *s &= !SEEN;
    }
}

/// Marks the ridge cells of the EDT as anchors (see the module docs).
fn mark_anchors(state: &mut [u8], dcell: &[f32], key: &[u32], pw: usize, h: usize, tol: f32) {
    let off = nbr_offsets(pw);
    const STEP: [f32; 8] = [
        1.0,
        std::f32::consts::SQRT_2,
        1.0,
        std::f32::consts::SQRT_2,
        1.0,
        std::f32::consts::SQRT_2,
        1.0,
        std::f32::consts::SQRT_2,
    ];
    for y in 1..=h {
        for p in y * pw + 1..(y + 1) * pw - 1 {
            if state[p] != FG {
                continue;
            }
            let d = dcell[p];
            let mut ok = true;
            for k in 0..8 {
                if d + STEP[k] - dcell[at(p, off[k])] < tol {
                    ok = false;
                    break;
                }
            }
            if !ok {
                continue;
            }
            let kp = key[p];
            let ridge = (0..4).any(|k| kp >= key[at(p, off[k])] && kp >= key[at(p, off[k + 4])]);
            if ridge {
                state[p] = ANCHOR;
            }
        }
    }
}

/// Distance-ordered homotopic thinning of the foreground, then removal of redundant cells.
fn thin(state: &mut [u8], key: &[u32], pw: usize) {
    let off = nbr_offsets(pw);
    // Counting sort of the deletable cells by key.
    let mut max_key = 0u32;
    let mut count_fg = 0usize;
    for (s, &k) in state.iter().zip(key) {
        if *s != BG {
            max_key = max_key.max(k);
            count_fg += 1;
        }
    }
    let mut start = vec![0u32; max_key as usize + 2];
    for (s, &k) in state.iter().zip(key) {
        if *s != BG {
            start[k as usize + 1] += 1;
        }
    }
    for i in 1..start.len() {
        start[i] += start[i - 1];
    }
    let mut order = vec![0u32; count_fg];
    let mut fill = start.clone();
    for (p, (s, &k)) in state.iter().zip(key).enumerate() {
        if *s != BG {
            order[fill[k as usize] as usize] = p as u32;
            fill[k as usize] += 1;
        }
    }
    drop(fill);

    let mut fifo: VecDeque<u32> = VecDeque::new();
    let visit = |state: &mut [u8], p: usize, level: u32, fifo: &mut VecDeque<u32>| {
        let s = state[p];
        if s == BG {
            return;
        }
        let m = nbr_mask(state, p, &off);
        if !SIMPLE[m as usize] {
            return;
        }
        // An anchor goes only where the ridge is a plateau two cells wide: it has an
        // anchor neighbour of the same key, and it is not the end of a line.
        if s == ANCHOR
            && (m.count_ones() < 2
                || !off
                    .iter()
                    .any(|&o| state[at(p, o)] == ANCHOR && key[at(p, o)] == key[p]))
        {
            return;
        }
        state[p] = BG;
        for &o in &off {
            let q = at(p, o);
            if state[q] != BG && key[q] <= level {
                fifo.push_back(q as u32);
            }
        }
    };
    for level in 0..=max_key {
        let (a, b) = (
            start[level as usize] as usize,
            start[level as usize + 1] as usize,
        );
        for &p in &order[a..b] {
            visit(state, p as usize, level, &mut fifo);
        }
        while let Some(p) = fifo.pop_front() {
            visit(state, p as usize, level, &mut fifo);
        }
    }
    drop(order);

    // Redundant cells (staircases, thick junctions): simple and not an end.
    let mut cells: Vec<usize> = (0..state.len()).filter(|&p| state[p] != BG).collect();
    loop {
        let mut changed = false;
        for &p in &cells {
            if state[p] == BG {
                continue;
            }
            let m = nbr_mask(state, p, &off);
            if m.count_ones() >= 2 && SIMPLE[m as usize] {
                state[p] = BG;
                changed = true;
            }
        }
        cells.retain(|&p| state[p] != BG);
        if !changed {
            break;
        }
    }
}

/// Skeleton, clearance map and path graph of a grid in one call.
pub fn path_graph(grid: &OccupancyGrid, cfg: &SkeletonConfig) -> (ClearanceMap, PathGraph) {
    let clearance = clearance_map(grid);
    let mask = skeletonize(grid, &clearance, cfg);
    let graph = build_graph(grid, &clearance, &mask, cfg);
    (clearance, graph)
}

/// A node while the graph is being built.
struct WNode {
    /// Padded index of the node's cell.
    pixel: usize,
    alive: bool,
}

/// An edge while the graph is being built: padded cells from `a`'s cell to `b`'s cell.
struct WEdge {
    a: usize,
    b: usize,
    pixels: Vec<usize>,
    length_m: f64,
    alive: bool,
}

/// Mark of a cell of the skeleton while tracing.
const NOT_SKEL: u32 = 0;
const LINE: u32 = 1;
const LINE_SEEN: u32 = 2;
/// Marks at or above `NODE_BASE` are `NODE_BASE + node id`.
const NODE_BASE: u32 = 3;

/// The path graph of a skeleton mask (see the module docs). `skeleton` holds one flag per
/// cell of `grid` (as returned by [`skeletonize`]); `clearance` is the grid's clearance
/// map. On a size mismatch the graph is empty (and an error is logged).
pub fn build_graph(
    grid: &OccupancyGrid,
    clearance: &ClearanceMap,
    skeleton: &[bool],
    cfg: &SkeletonConfig,
) -> PathGraph {
    let (w, h) = (grid.width, grid.height);
    if skeleton.len() != w * h || clearance.dist_m.len() != w * h {
        tracing::error!("build_graph: skeleton or clearance map does not match the grid");
        return PathGraph::default();
    }
    let pw = w + 2;
    let plen = pw * (h + 2);
    let off = nbr_offsets(pw);
    let res = grid.resolution;
    let cell_of = |p: usize| (p % pw - 1, p / pw - 1);
    let clear_at = |p: usize| clearance.at(cell_of(p));

    // Marks, and the neighbour count of every skeleton cell.
    let mut mark = vec![NOT_SKEL; plen];
    let mut skel: Vec<usize> = Vec::new();
    for y in 0..h {
        for x in 0..w {
            if skeleton[y * w + x] {
                let p = (y + 1) * pw + x + 1;
                mark[p] = LINE;
                skel.push(p);
            }
        }
    }
    let degree =
        |mark: &[u32], p: usize| off.iter().filter(|&&o| mark[at(p, o)] != NOT_SKEL).count();

    // Nodes: ends and isolated cells alone, junction cells clustered.
    let mut nodes: Vec<WNode> = Vec::new();
    let mut node_pixels: Vec<Vec<usize>> = Vec::new();
    let junction: Vec<bool> = skel.iter().map(|&p| degree(&mark, p) >= 3).collect();
    let mut is_junction = HashSet::new();
    for (&p, &j) in skel.iter().zip(&junction) {
        if j {
            is_junction.insert(p);
        }
    }
    for (&p, &j) in skel.iter().zip(&junction) {
        if mark[p] >= NODE_BASE {
            continue;
        }
        let deg = degree(&mark, p);
        if j {
            let id = nodes.len() as u32;
            let mut members = vec![p];
            mark[p] = NODE_BASE + id;
            let mut i = 0;
            while i < members.len() {
                let c = members[i];
                for &o in &off {
                    let q = at(c, o);
                    if mark[q] == LINE && is_junction.contains(&q) {
                        mark[q] = NODE_BASE + id;
                        members.push(q);
                    }
                }
                i += 1;
            }
            // The member with the most clearance, ties to the centroid.
            let (mut cx, mut cy) = (0.0, 0.0);
            for &m in &members {
                cx += (m % pw) as f64;
                cy += (m / pw) as f64;
            }
            let k = members.len() as f64;
            let (cx, cy) = (cx / k, cy / k);
            let score = |m: usize| {
                let dx = (m % pw) as f64 - cx;
                let dy = (m / pw) as f64 - cy;
                (clear_at(m), -(dx * dx + dy * dy))
            };
            let mut best = members[0];
            for &m in &members[1..] {
                let (a, b) = (score(m), score(best));
                if a.0 > b.0 || (a.0 == b.0 && a.1 > b.1) {
                    best = m;
                }
            }
            nodes.push(WNode {
                pixel: best,
                alive: true,
            });
            node_pixels.push(members);
        } else if deg <= 1 {
            let id = nodes.len() as u32;
            mark[p] = NODE_BASE + id;
            nodes.push(WNode {
                pixel: p,
                alive: true,
            });
            node_pixels.push(vec![p]);
        }
    }

    // Trace the chains between nodes.
    let mut edges: Vec<WEdge> = Vec::new();
    let mut direct: HashSet<(usize, usize)> = HashSet::new();
    let mut id = 0;
    loop {
        while id < nodes.len() {
            let members = std::mem::take(&mut node_pixels[id]);
            for &c in &members {
                for &o in &off {
                    let q = at(c, o);
                    let mq = mark[q];
                    if mq >= NODE_BASE {
                        let other = (mq - NODE_BASE) as usize;
                        if other != id && direct.insert((id.min(other), id.max(other))) {
                            let pixels = vec![nodes[id].pixel, c, q, nodes[other].pixel];
                            edges.push(new_edge(id, other, pixels, pw, res));
                        }
                    } else if mq == LINE
                        && let Some(e) = trace(&mut mark, &nodes, id, c, q, &off, pw, res)
                    {
                        edges.push(e);
                    }
                }
            }
            node_pixels[id] = members;
            id += 1;
        }
        // Cycles without any node: a loop node on their first cell.
        let Some(&p) = skel.iter().find(|&&p| mark[p] == LINE) else {
            break;
        };
        let nid = nodes.len() as u32;
        mark[p] = NODE_BASE + nid;
        nodes.push(WNode {
            pixel: p,
            alive: true,
        });
        node_pixels.push(vec![p]);
    }

    let mut g = WorkGraph {
        nodes,
        edges,
        pw,
        res,
    };
    g.merge_degree_two();
    g.prune_spurs(cfg.min_spur_m);
    g.finish(grid, clearance, cfg)
}

/// A new edge with its pixel length.
fn new_edge(a: usize, b: usize, mut pixels: Vec<usize>, pw: usize, res: f64) -> WEdge {
    pixels.dedup();
    let length_m = pixel_length(&pixels, pw) * res;
    WEdge {
        a,
        b,
        pixels,
        length_m,
        alive: true,
    }
}

/// Length of a chain of padded cells, in cells.
fn pixel_length(pixels: &[usize], pw: usize) -> f64 {
    pixels
        .windows(2)
        .map(|w| {
            let dx = (w[0] % pw).abs_diff(w[1] % pw) as f64;
            let dy = (w[0] / pw).abs_diff(w[1] / pw) as f64;
            (dx * dx + dy * dy).sqrt()
        })
        .sum()
}

/// Follows a chain of line cells from node `from` (cell `c`) through `q`.
#[allow(clippy::too_many_arguments)]
fn trace(
    mark: &mut [u32],
    nodes: &[WNode],
    from: usize,
    c: usize,
    q: usize,
    off: &[isize; 8],
    pw: usize,
    res: f64,
) -> Option<WEdge> {
    let mut pixels = vec![nodes[from].pixel, c, q];
    mark[q] = LINE_SEEN;
    let mut cur = q;
    loop {
        let mut other_node = None;
        let mut back_home = None;
        let mut next = None;
        for &o in off.iter() {
            let r = at(cur, o);
            let m = mark[r];
            if m >= NODE_BASE {
                let n = (m - NODE_BASE) as usize;
                if n != from {
                    if other_node.is_none() {
                        other_node = Some((n, r));
                    }
                } else if back_home.is_none() {
                    back_home = Some(r);
                }
            } else if m == LINE && next.is_none() {
                next = Some(r);
            }
        }
        if let Some((n, r)) = other_node {
            pixels.push(r);
            pixels.push(nodes[n].pixel);
            return Some(new_edge(from, n, pixels, pw, res));
        }
        if let Some(r) = next {
            mark[r] = LINE_SEEN;
            pixels.push(r);
            cur = r;
            continue;
        }
        if let Some(r) = back_home
            && pixels.len() > 3
        {
            pixels.push(r);
            pixels.push(nodes[from].pixel);
            return Some(new_edge(from, from, pixels, pw, res));
        }
        // A chain that stops without reaching a node (a thick spot): dropped.
        return None;
    }
}

/// The graph while it is pruned.
struct WorkGraph {
    nodes: Vec<WNode>,
    edges: Vec<WEdge>,
    pw: usize,
    res: f64,
}

impl WorkGraph {
    /// Incident alive edges of every node (a self-loop appears twice).
    fn incidence(&self) -> Vec<Vec<usize>> {
        let mut inc = vec![Vec::new(); self.nodes.len()];
        for (i, e) in self.edges.iter().enumerate() {
            if e.alive {
                inc[e.a].push(i);
                inc[e.b].push(i);
            }
        }
        inc
    }

    /// Merges every node with exactly two incident edges (not one self-loop) into one edge.
    fn merge_degree_two(&mut self) {
        let mut inc = self.incidence();
        for (n, list) in inc.clone().into_iter().enumerate() {
            // Merging never changes the degree of another node: one sweep is enough, as
            // long as the lists of the merged edges' ends are kept up to date.
            let list: Vec<usize> = if list.len() == 2 {
                inc[n].clone()
            } else {
                continue;
            };
            if !self.nodes[n].alive || list.len() != 2 || list[0] == list[1] {
                continue;
            }
            let (e1, e2) = (list[0], list[1]);
            let mut p1 = self.edges[e1].pixels.clone();
            let other1 = if self.edges[e1].b == n {
                self.edges[e1].a
            } else {
                p1.reverse();
                self.edges[e1].b
            };
            let mut p2 = self.edges[e2].pixels.clone();
            let other2 = if self.edges[e2].a == n {
                self.edges[e2].b
            } else {
                p2.reverse();
                self.edges[e2].a
            };
            // p1 ends at n, p2 starts at n.
            p1.pop();
            p1.extend(p2);
            self.edges[e1].alive = false;
            self.edges[e2].alive = false;
            self.nodes[n].alive = false;
            inc[n].clear();
            let ne = self.edges.len();
            self.edges
                .push(new_edge(other1, other2, p1, self.pw, self.res));
            for (other, old) in [(other1, e1), (other2, e2)] {
                if let Some(i) = inc[other].iter().position(|&e| e == old) {
                    inc[other][i] = ne;
                }
            }
        }
    }

    /// Prunes short spurs until none is left (see the module docs).
    fn prune_spurs(&mut self, min_spur_m: f64) {
        loop {
            let inc = self.incidence();
            let deg: Vec<usize> = inc.iter().map(Vec::len).collect();
            let mut by_junction: Vec<Vec<(usize, usize)>> = vec![Vec::new(); self.nodes.len()];
            for (i, e) in self.edges.iter().enumerate() {
                if !e.alive || e.a == e.b || e.length_m >= min_spur_m {
                    continue;
                }
                let (end, j) = if deg[e.a] == 1 && deg[e.b] >= 3 {
                    (e.a, e.b)
                } else if deg[e.b] == 1 && deg[e.a] >= 3 {
                    (e.b, e.a)
                } else {
                    continue;
                };
                by_junction[j].push((i, end));
            }
            let mut removed = false;
            for (j, spurs) in by_junction.iter_mut().enumerate() {
                if spurs.is_empty() {
                    continue;
                }
                if spurs.len() >= deg[j] {
                    // All it has are spurs: keep the longest.
                    let mut best = 0;
                    for (k, &(e, _)) in spurs.iter().enumerate() {
                        if self.edges[e].length_m > self.edges[spurs[best].0].length_m {
                            best = k;
                        }
                    }
                    spurs.swap_remove(best);
                }
                for &(e, end) in spurs.iter() {
                    self.edges[e].alive = false;
                    self.nodes[end].alive = false;
                    removed = true;
                }
            }
            if !removed {
                return;
            }
            self.merge_degree_two();
        }
    }

    /// The final graph: compact indices, kinds, simplified polylines, components.
    fn finish(
        self,
        grid: &OccupancyGrid,
        clearance: &ClearanceMap,
        cfg: &SkeletonConfig,
    ) -> PathGraph {
        let pw = self.pw;
        let cell_of = |p: usize| (p % pw - 1, p / pw - 1);
        let inc = self.incidence();
        let mut new_id = vec![usize::MAX; self.nodes.len()];
        let mut graph = PathGraph::default();
        for (i, n) in self.nodes.iter().enumerate() {
            if !n.alive {
                continue;
            }
            let list = &inc[i];
            let self_loops = list
                .iter()
                .filter(|&&e| self.edges[e].a == self.edges[e].b)
                .count();
            let kind = match list.len() {
                0 | 1 => NodeKind::End,
                2 if self_loops == 2 => NodeKind::Loop,
                2 => NodeKind::End,
                _ => NodeKind::Junction,
            };
            new_id[i] = graph.nodes.len();
            let cell = cell_of(n.pixel);
            graph.nodes.push(GraphNode {
                position: grid.cell_center(cell),
                clearance_m: clearance.at(cell),
                kind,
                component: 0,
            });
        }
        let tol = cfg.simplify_tolerance_cells.max(0.0) * grid.resolution;
        for e in self.edges.iter().filter(|e| e.alive) {
            let (a, b) = (new_id[e.a], new_id[e.b]);
            if a == usize::MAX || b == usize::MAX {
                continue;
            }
            let points: Vec<Point2<f64>> = e
                .pixels
                .iter()
                .map(|&p| grid.cell_center(cell_of(p)))
                .collect();
            let min_clearance_m = e
                .pixels
                .iter()
                .map(|&p| clearance.at(cell_of(p)))
                .fold(f64::INFINITY, f64::min);
            let polyline = simplify(grid, &points, tol);
            graph.edges.push(GraphEdge {
                from: a,
                to: b,
                length_m: polyline_length(&polyline),
                polyline,
                min_clearance_m,
            });
        }
        // Components.
        let adj = graph.adjacency();
        let mut comp = vec![usize::MAX; graph.nodes.len()];
        let mut count = 0;
        for s in 0..graph.nodes.len() {
            if comp[s] != usize::MAX {
                continue;
            }
            comp[s] = count;
            let mut stack = vec![s];
            while let Some(n) = stack.pop() {
                for &(_, m) in &adj[n] {
                    if comp[m] == usize::MAX {
                        comp[m] = count;
                        stack.push(m);
                    }
                }
            }
            count += 1;
        }
        for (n, c) in graph.nodes.iter_mut().zip(comp) {
            n.component = c;
        }
        graph.component_count = count;
        if count > 1 {
            tracing::info!(
                components = count,
                sizes = ?graph.component_sizes(),
                "the path graph has disconnected components"
            );
        }
        graph
    }
}

/// Douglas–Peucker simplification that keeps a point whenever the shortcut would cross a
/// cell that is not free.
fn simplify(grid: &OccupancyGrid, points: &[Point2<f64>], tol: f64) -> Vec<Point2<f64>> {
    if points.len() <= 2 || tol <= 0.0 {
        let mut v = points.to_vec();
        v.dedup();
        return v;
    }
    let mut keep = vec![false; points.len()];
    keep[0] = true;
    keep[points.len() - 1] = true;
    let mut stack = vec![(0usize, points.len() - 1)];
    while let Some((i, j)) = stack.pop() {
        if j <= i + 1 {
            continue;
        }
        let (a, b) = (points[i], points[j]);
        let ab = b - a;
        let len = ab.norm();
        let mut worst = (0.0f64, i + 1);
        for (k, p) in points.iter().enumerate().take(j).skip(i + 1) {
            let ap = p - a;
            let d = if len > 0.0 {
                (ab.x * ap.y - ab.y * ap.x).abs() / len
            } else {
                ap.norm()
            };
            if d > worst.0 {
                worst = (d, k);
            }
        }
        if worst.0 <= tol && grid.line_is_free(a, b) {
            continue;
        }
        keep[worst.1] = true;
        stack.push((i, worst.1));
        stack.push((worst.1, j));
    }
    let mut v: Vec<Point2<f64>> = points
        .iter()
        .zip(&keep)
        .filter(|(_, k)| **k)
        .map(|(p, _)| *p)
        .collect();
    v.dedup();
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{FREE, OCCUPIED};
    use crate::synth::office_grid;

    const RES: f64 = 0.05;

    /// A grid of `w × h` cells, all walls, with free rectangles `[x0, x1) × [y0, y1)`.
    fn carve(w: usize, h: usize, free: &[(usize, usize, usize, usize)]) -> OccupancyGrid {
        let mut g = OccupancyGrid::new(w, h, RES, [0.0, 0.0], OCCUPIED);
        for &(x0, y0, x1, y1) in free {
            for y in y0..y1 {
                for x in x0..x1 {
                    g.set((x, y), FREE);
                }
            }
        }
        g
    }

    fn fill(g: &mut OccupancyGrid, (x0, y0, x1, y1): (usize, usize, usize, usize)) {
        for y in y0..y1 {
            for x in x0..x1 {
                g.set((x, y), OCCUPIED);
            }
        }
    }

    fn count(g: &PathGraph, kind: NodeKind) -> usize {
        g.nodes.iter().filter(|n| n.kind == kind).count()
    }

    /// Every polyline point and segment is in free space with clearance.
    fn assert_sound(grid: &OccupancyGrid, cm: &ClearanceMap, g: &PathGraph) {
        for e in &g.edges {
            assert_eq!(e.polyline.first(), Some(&g.nodes[e.from].position));
            assert_eq!(e.polyline.last(), Some(&g.nodes[e.to].position));
            for p in &e.polyline {
                let c = grid.cell_at(*p).expect("inside");
                assert!(grid.is_free(c), "{p:?} not free");
                assert!(cm.at(c) > 0.0);
            }
            for s in e.polyline.windows(2) {
                assert!(grid.line_is_free(s[0], s[1]), "{:?} crosses a wall", s);
            }
            assert!(e.length_m > 0.0);
            assert!(e.min_clearance_m > 0.0);
        }
    }

    /// No 2×2 block of skeleton cells: one cell wide.
    fn assert_thin(w: usize, h: usize, mask: &[bool]) {
        for y in 0..h.saturating_sub(1) {
            for x in 0..w.saturating_sub(1) {
                let i = y * w + x;
                assert!(
                    !(mask[i] && mask[i + 1] && mask[i + w] && mask[i + w + 1]),
                    "2x2 block at {x},{y}"
                );
            }
        }
    }

    fn graph_of(grid: &OccupancyGrid) -> (ClearanceMap, Vec<bool>, PathGraph) {
        let cfg = SkeletonConfig::default();
        let cm = clearance_map(grid);
        let mask = skeletonize(grid, &cm, &cfg);
        let g = build_graph(grid, &cm, &mask, &cfg);
        assert_sound(grid, &cm, &g);
        assert_thin(grid.width, grid.height, &mask);
        (cm, mask, g)
    }

    #[test]
    fn simple_point_table() {
        assert!(!SIMPLE[0]); // isolated point
        assert!(!SIMPLE[255]); // interior point
        assert!(SIMPLE[0b0000_0001]); // end of a line
        assert!(!SIMPLE[0b0001_0001]); // middle of a horizontal line
        assert!(SIMPLE[0b0000_0111]); // corner of a blob
        assert!(!SIMPLE[0b0010_0010]); // diagonal line
    }

    #[test]
    fn straight_corridor_gives_one_centred_edge() {
        // 11 m × 2 m of free space, walls around.
        let grid = carve(240, 60, &[(10, 10, 230, 50)]);
        let (_, _, g) = graph_of(&grid);
        assert_eq!(g.edges.len(), 1, "{g:#?}");
        assert_eq!(count(&g, NodeKind::End), 2);
        let centre_y = 30.0 * RES;
        for p in &g.edges[0].polyline {
            assert!((p.y - centre_y).abs() <= RES + 1e-9, "{p:?}");
        }
        // It runs most of the corridor: it stops one half-width from each end.
        assert!(
            g.edges[0].length_m > 11.0 - 2.0 - 0.3,
            "{}",
            g.edges[0].length_m
        );
        assert_eq!(g.component_count, 1);
    }

    #[test]
    fn cross_and_tee_give_one_junction() {
        // Corridors 2 m wide, arms 4 m long.
        let plus = carve(200, 200, &[(10, 80, 190, 120), (80, 10, 120, 190)]);
        let (_, _, g) = graph_of(&plus);
        assert_eq!(count(&g, NodeKind::Junction), 1, "{g:#?}");
        assert_eq!(g.edges.len(), 4, "{g:#?}");
        assert_eq!(count(&g, NodeKind::End), 4);
        let j = g
            .nodes
            .iter()
            .find(|n| n.kind == NodeKind::Junction)
            .expect("junction");
        assert!(
            (j.position - Point2::new(5.0, 5.0)).norm() < 2.0 * RES,
            "{:?}",
            j.position
        );

        let tee = carve(200, 200, &[(10, 80, 190, 120), (80, 80, 120, 190)]);
        let (_, _, g) = graph_of(&tee);
        assert_eq!(count(&g, NodeKind::Junction), 1, "{g:#?}");
        assert_eq!(g.edges.len(), 3);
        assert_eq!(count(&g, NodeKind::End), 3);
    }

    #[test]
    fn pillar_gives_a_loop() {
        // A 6 m × 5 m room with a 1 m × 1 m pillar in the middle.
        let mut grid = carve(140, 120, &[(10, 10, 130, 110)]);
        fill(&mut grid, (60, 50, 80, 70));
        let (_, mask, g) = graph_of(&grid);
        // Euler characteristic of free space: 1 component − 1 hole = 0 = V − E.
        assert_eq!(g.component_count, 1);
        assert_eq!(g.nodes.len() as i64 - g.edges.len() as i64, 0, "{g:#?}");
        // The skeleton goes around the pillar: cells on all four sides.
        let on = |x0: usize, x1: usize, y0: usize, y1: usize| {
            (y0..y1).any(|y| (x0..x1).any(|x| mask[y * 140 + x]))
        };
        assert!(on(60, 80, 70, 110) && on(60, 80, 10, 50));
        assert!(on(10, 60, 50, 70) && on(80, 130, 50, 70));
    }

    #[test]
    fn door_recesses_do_not_sprout_spurs() {
        // 12 m × 2 m corridor with 1 m × 0.4 m recesses on both sides every 3 m.
        let mut rects = vec![(10, 20, 250, 60)];
        for i in 0..4 {
            let x = 30 + i * 60;
            rects.push((x, 12, x + 20, 20));
            rects.push((x + 10, 60, x + 30, 68));
        }
        let grid = carve(260, 80, &rects);
        let (_, _, g) = graph_of(&grid);
        assert_eq!(count(&g, NodeKind::Junction), 0, "{g:#?}");
        assert_eq!(g.edges.len(), 1);
    }

    #[test]
    fn two_rooms_two_components_and_small_ones_skipped() {
        let grid = carve(
            200,
            100,
            &[(10, 10, 90, 90), (110, 10, 190, 90), (95, 40, 105, 50)],
        );
        let cfg = SkeletonConfig::default();
        let cm = clearance_map(&grid);
        let sk = skeletonize_report(&grid, &cm, &cfg);
        // The 0.5 m × 0.5 m closet is walkable only in its very centre: skipped.
        assert_eq!(sk.skipped.len(), 1, "{:?}", sk.skipped);
        assert!((sk.skipped[0].centroid - Point2::new(5.0, 2.25)).norm() < 0.1);
        let g = build_graph(&grid, &cm, &sk.mask, &cfg);
        assert_eq!(g.component_count, 2);
        assert_eq!(g.component_sizes().len(), 2);
        assert_sound(&grid, &cm, &g);
    }

    #[test]
    fn office_graph_is_sound_and_connected() {
        let grid = office_grid(600, 500, 3);
        let (_, mask, g) = graph_of(&grid);
        assert!(mask.iter().any(|&m| m));
        assert!(count(&g, NodeKind::Junction) > 10, "{}", g.nodes.len());
        // Rooms hang off the corridors through their doors: one big component.
        let sizes = g.component_sizes();
        assert!(sizes[0] as f64 > 0.9 * g.nodes.len() as f64, "{sizes:?}");
        // No degree-2 nodes are left but loop nodes.
        let mut degree = vec![0; g.nodes.len()];
        for e in &g.edges {
            degree[e.from] += 1;
            degree[e.to] += 1;
        }
        for (n, d) in g.nodes.iter().zip(degree) {
            if n.kind != NodeKind::Loop {
                assert_ne!(d, 2, "{n:?}");
            }
        }
    }

    #[test]
    fn mismatched_inputs_give_empty_results() {
        let grid = carve(20, 20, &[(2, 2, 18, 18)]);
        let other = clearance_map(&carve(10, 10, &[]));
        let cfg = SkeletonConfig::default();
        assert!(skeletonize(&grid, &other, &cfg).iter().all(|&m| !m));
        assert_eq!(build_graph(&grid, &other, &[], &cfg), PathGraph::default());
    }
}
