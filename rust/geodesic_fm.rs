//! Geodesic distances that cross the neighbourhood graph's triangles instead of following
//! its edges: Dijkstra with fast-marching updates (Kimmel and Sethian, 1998; Mémoli and
//! Sapiro, 2005, on point clouds).
//!
//! A shortest path on the k-NN graph zigzags from sample to sample. Its length overestimates
//! the geodesic by an amount that depends on how the samples happen to lie, and that error
//! is correlated over many neighbour spacings: the embedding comes out wavy. Here a node may
//! also be reached through any point of a segment between two neighbours `u`, `w` that are
//! themselves joined by an edge (a triangle `x u w` of the graph), with the distance along
//! the segment interpolated linearly between `T(u)` and `T(w)`. The update is exact for a
//! plane wave and, where the distance is convex (flat space), never undercuts the true
//! geodesic; it needs no coordinates, only the three edge lengths of each triangle.

use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::prelude::*;

use crate::alloc::filled;
use crate::error::{Error, Result};
use crate::geodesic::{check_connected, check_sources, IndexedHeap, Relabelled};
use crate::graph::Graph;

/// The shape of a triangle `x u w`, as the update of `x` through the segment `w u` needs it.
///
/// Along the line from `w` to `u`, `x`'s foot lies `foot` from `w` and `x` lies `height` off
/// the line. The segment's length is the edge `u -> w`'s: its inverse is kept there, once for
/// all the triangles on it, so that a corner is 16 bytes (24 with it, 7% slower searches).
#[derive(Clone, Copy)]
struct Corner {
    foot: f64,
    height: f64,
}

impl Corner {
    /// From the triangle's sides: `x` lies `a` from `u` and `b` from `w`; `u`, `w` are `l`
    /// apart.
    fn new(a: f64, b: f64, l: f64) -> Self {
        let foot = if l > 0.0 { (b * b - a * a + l * l) / (2.0 * l) } else { 0.0 };
        let height = (b * b - foot * foot).max(0.0).sqrt();
        Self { foot, height }
    }

    /// Arrival time at `x` through the segment, given `u` reached at `tu` and `w` at `tw`
    /// and the segment's [`inverse_length`]; infinity when the best crossing is an end point (the plain edges cover those), or
    /// when `tw` is infinite.
    ///
    /// Crossing at `s` from `w` arrives at `tw + (tu - tw) s / l + |x - p(s)|`. With
    /// `slope = (tw - tu) / l`, its minimum lies at `s = foot + slope h / c`, `c = sqrt(1 -
    /// slope^2)`, and is `tw - slope foot + h c`: one square root, no division. The tests
    /// are combined into one select rather than branches, since which corner a front crosses
    /// is as good as random (measured in `docs/design-notes.md`).
    #[inline]
    fn arrival(&self, tu: f64, tw: f64, inv_len: f64) -> f64 {
        let slope = (tw - tu) * inv_len;
        // |slope| >= 1, an infinite tw or a segment of length 0 leave c = 0 (`max` drops a
        // NaN), and then no s_c passes the test below.
        let c = (1.0 - slope * slope).max(0.0).sqrt();
        // 0 < s < l, multiplied through by c / l > 0.
        let s_c = (self.foot * c + slope * self.height) * inv_len;
        let value = tw - slope * self.foot + self.height * c;
        if (s_c > 0.0) & (s_c < c) {
            value
        } else {
            f64::INFINITY
        }
    }
}

/// `1 / l`, infinite for a segment of length 0 (no segment to cross).
fn inverse_length(l: f64) -> f64 {
    if l > 0.0 {
        1.0 / l
    } else {
        f64::INFINITY
    }
}

/// Rows of at most this many neighbours name their triangles with one bit mask per edge.
const MASK_BITS: usize = 64;

/// Searches advanced side by side on one thread (see [`shortest_paths_fast_marching`]).
const BATCH: usize = 4;

/// An edge `u -> x` with all that the update of `x` reads about it, in one place.
#[derive(Clone, Copy)]
struct Edge {
    /// Bit `j` set where `u`'s `j`-th neighbour `w` closes a triangle `x u w` (rows of at
    /// most [`MASK_BITS`] neighbours; 0 in longer ones).
    mask: u64,
    weight: f64,
    /// [`inverse_length`] of the weight, for the triangles on the segment `u x`.
    inv_weight: f64,
    x: u32,
    /// The edge's corners start at `corners[first]`, in increasing `j`; the next edge's
    /// start where they end.
    first: u32,
}

/// The triangles around each node `u`: for each of its edges `u -> x`, which other
/// neighbours `w` of `u` close a triangle `x u w`, and the triangle's shape.
///
/// Neighbours are named by their position `j` in `u`'s row. When `u` is settled, the update
/// it owes an unsettled neighbour `x` runs only through the neighbours `w` already settled:
/// with those as a bit mask, `mask & settled` names just the corners that can cross, a
/// third of all on the 2-link arm's graph (N = 4000). Reading every corner to find them, a
/// search took 2.9 ms on one thread; through the masks 1.6 ms.
struct Fans {
    /// Parallel to the graph's CSR entries, and one more holding the end of the last.
    edges: Vec<Edge>,
    corners: Vec<Corner>,
    /// `j` of each corner, for the rows longer than [`MASK_BITS`].
    corner_j: Vec<u32>,
}

/// One node's part of [`Fans`] while it is built: each edge's mask and number of corners,
/// the corners, their `j`.
type NodeFan = (Vec<(u64, u32)>, Vec<Corner>, Vec<u32>);

impl Fans {
    fn new(graph: &Graph) -> Result<Self> {
        let n = graph.n;
        let per_node: Vec<NodeFan> = (0..n)
            .into_par_iter()
            .map_init(
                || (vec![u32::MAX; n], Vec::new()),
                |(position, found), u| {
                    let row = graph.indptr[u]..graph.indptr[u + 1];
                    for (j, &v) in graph.indices[row.clone()].iter().enumerate() {
                        position[v as usize] = j as u32; // a repeated neighbour: its last copy
                    }
                    let short = row.len() <= MASK_BITS;
                    let mut counts = Vec::with_capacity(row.len());
                    let (mut corners, mut corner_j) = (Vec::new(), Vec::new());
                    for p in row.clone() {
                        let x = graph.indices[p] as usize;
                        found.clear();
                        for q in graph.indptr[x]..graph.indptr[x + 1] {
                            let w = graph.indices[q] as usize;
                            if w != u && position[w] != u32::MAX {
                                found.push((position[w], graph.weights[q]));
                            }
                        }
                        // Stable: of a neighbour repeated in x's row, the first copy stays.
                        found.sort_by_key(|&(j, _)| j);
                        found.dedup_by_key(|&mut (j, _)| j);
                        let mut mask = 0u64;
                        for &(j, b) in found.iter() {
                            let l = graph.weights[graph.indptr[u] + j as usize];
                            corners.push(Corner::new(graph.weights[p], b, l));
                            corner_j.push(j);
                            if short {
                                mask |= 1 << j;
                            }
                        }
                        counts.push((mask, found.len() as u32));
                    }
                    for &v in &graph.indices[row] {
                        position[v as usize] = u32::MAX;
                    }
                    (counts, corners, corner_j)
                },
            )
            .collect();
        let total: usize = per_node.iter().map(|(_, c, _)| c.len()).sum();
        let Ok(end) = u32::try_from(total) else {
            return Err(Error::InvalidArgument(format!(
                "the graph has {total} triangle corners; fast marching indexes at most 2^32"
            )));
        };
        let mut edges = Vec::with_capacity(graph.indices.len() + 1);
        let (mut corners, mut corner_j) = (Vec::with_capacity(total), Vec::with_capacity(total));
        for (counts, c, j) in per_node {
            let mut first = corners.len() as u32; // total fits in u32
            for (mask, count) in counts {
                let p = edges.len();
                let weight = graph.weights[p];
                let inv_weight = inverse_length(weight);
                edges.push(Edge { mask, weight, inv_weight, x: graph.indices[p], first });
                first += count;
            }
            corners.extend(c);
            corner_j.extend(j);
        }
        edges.push(Edge { mask: 0, weight: 0.0, inv_weight: 0.0, x: 0, first: end });
        Ok(Self { edges, corners, corner_j })
    }
}

/// One single-source search with triangle updates, settled a node at a time.
#[derive(Default)]
struct Search {
    /// Tentative times, final once settled.
    dist: Vec<f64>,
    /// The final time of each settled node, infinity before: one load tells both.
    known: Vec<f64>,
    heap: IndexedHeap,
}

impl Search {
    fn start(&mut self, n: usize, source: usize) {
        self.dist.clear();
        self.dist.resize(n, f64::INFINITY);
        self.known.clear();
        self.known.resize(n, f64::INFINITY);
        self.heap.reset(n);
        self.dist[source] = 0.0;
        self.heap.push_or_decrease(source as u32, &self.dist);
    }

    /// Settles the nearest node and updates its unsettled neighbours, along the edges and
    /// through the triangles whose third node is settled; false when no node is left.
    ///
    /// `near` is scratch for the known times of the node's neighbours.
    fn step(&mut self, graph: &Graph, fans: &Fans, near: &mut Vec<f64>) -> bool {
        let Some(node) = self.heap.pop(&self.dist) else { return false };
        let (dist, heap) = (&mut self.dist, &mut self.heap);
        let u = node as usize;
        let tu = dist[u];
        self.known[u] = tu;
        let first = graph.indptr[u];
        let degree = graph.indptr[u + 1] - first;
        let edges = &fans.edges[first..=first + degree];
        near.clear();
        near.extend(edges[..degree].iter().map(|e| self.known[e.x as usize]));
        let mut relax = |x: usize, best: f64| {
            if best < dist[x] {
                dist[x] = best;
                heap.push_or_decrease(x as u32, dist);
            }
        };
        if degree <= MASK_BITS {
            let settled =
                near.iter().enumerate().fold(0u64, |m, (j, &t)| m | (u64::from(t < f64::INFINITY) << j));
            let mut open = if degree == 0 { 0 } else { !settled & (u64::MAX >> (MASK_BITS - degree)) };
            while open != 0 {
                let i = open.trailing_zeros() as usize;
                open &= open - 1;
                let e = edges[i];
                let mut best = tu + e.weight;
                let mut through = e.mask & settled;
                while through != 0 {
                    let j = through.trailing_zeros();
                    through &= through - 1;
                    // The corners are stored in increasing j: j's rank among the mask's bits.
                    let r = e.first as usize + (e.mask & ((1u64 << j) - 1)).count_ones() as usize;
                    let a = fans.corners[r].arrival(tu, near[j as usize], edges[j as usize].inv_weight);
                    // Never NaN, so a plain comparison does: one instruction, where `min`
                    // takes five.
                    best = if a < best { a } else { best };
                }
                relax(e.x as usize, best);
            }
        } else {
            for (i, e) in edges[..degree].iter().enumerate() {
                if near[i] < f64::INFINITY {
                    continue;
                }
                let mut best = tu + e.weight;
                for r in e.first as usize..edges[i + 1].first as usize {
                    let j = fans.corner_j[r] as usize;
                    best = best.min(fans.corners[r].arrival(tu, near[j], edges[j].inv_weight));
                }
                relax(e.x as usize, best);
            }
        }
        true
    }
}

/// Distances from each of `sources` to every node, reaching nodes across the graph's
/// triangles as well as along its edges: row-major `sources.len() x n`, `f64::INFINITY`
/// where a node cannot be reached.
///
/// Unlike edge paths these are not symmetric: `d(s, t)` and `d(t, s)` are two estimates of
/// the same geodesic. [`all_pairs_fast_marching`] keeps the smaller.
///
/// Each search is on its own, so a row does not depend on the other sources. A thread
/// advances [`BATCH`] searches from sources close in the graph side by side, a node each in
/// turn: their fronts pass the same nodes at about the same time, and each node's triangles
/// are read from cache by the searches after the first (on the 2-link arm's graph, L2 misses
/// per search 55k -> 20k in cachegrind, all pairs 2.21 -> 2.03 s on 2 cores).
///
/// # Errors
/// [`Error::InvalidArgument`] if a source is out of range or the graph has more than 2^32
/// triangle corners; the graph's own checks.
pub fn shortest_paths_fast_marching(graph: &Graph, sources: &[usize]) -> Result<Vec<f64>> {
    shortest_paths_fast_marching_counted(graph, sources, &AtomicUsize::new(0))
}

/// [`shortest_paths_fast_marching`], adding to `done` the rows finished as they finish, so
/// that another thread can show the progress of a long search.
///
/// # Errors
/// As [`shortest_paths_fast_marching`].
pub fn shortest_paths_fast_marching_counted(
    graph: &Graph,
    sources: &[usize],
    done: &AtomicUsize,
) -> Result<Vec<f64>> {
    check_sources(graph, sources)?;
    let n = graph.n;
    let mut out = filled(sources.len(), n, 0.0f64, "geodesic distances")?;
    if n == 0 {
        return Ok(out);
    }
    let local = Relabelled::new(graph);
    let fans = Fans::new(&local.graph)?;
    // Breadth-first numbers: consecutive sources lie close together.
    let mut rows: Vec<(u32, &mut [f64])> =
        out.chunks_mut(n).zip(sources).map(|(row, &s)| (local.new_id[s], row)).collect();
    rows.sort_by_key(|&(s, _)| s);
    let scratch = || (Vec::<Search>::new(), Vec::new());
    rows.par_chunks_mut(BATCH).for_each_init(scratch, |(searches, near), batch| {
        searches.resize_with(batch.len(), Search::default);
        for (search, (s, _)) in searches.iter_mut().zip(batch.iter()) {
            search.start(n, *s as usize);
        }
        let mut busy = true;
        while busy {
            busy = false;
            for search in searches.iter_mut() {
                busy |= search.step(&local.graph, &fans, near);
            }
        }
        for (search, (_, row)) in searches.iter().zip(batch.iter_mut()) {
            for (o, &v) in row.iter_mut().zip(&local.new_id) {
                *o = search.dist[v as usize];
            }
        }
        done.fetch_add(batch.len(), Ordering::Relaxed);
    });
    Ok(out)
}

/// All-pairs distances with triangle updates, `n x n` and symmetric: each pair keeps the
/// smaller of its two one-way estimates (both are upper bounds where the geodesic distance
/// is convex). Fails if the graph is disconnected.
///
/// # Errors
/// [`Error::Disconnected`] with the component sizes, as well as those of
/// [`shortest_paths_fast_marching`].
pub fn all_pairs_fast_marching(graph: &Graph) -> Result<Vec<f64>> {
    check_connected(graph)?;
    let n = graph.n;
    let sources: Vec<usize> = (0..n).collect();
    let mut d = shortest_paths_fast_marching(graph, &sources)?;
    symmetrise_min(&mut d, n);
    Ok(d)
}

/// `d[i][j] = d[j][i] = min(d[i][j], d[j][i])` for a row-major `n x n` matrix, tile by tile so
/// that the transposed reads stay in cache.
pub fn symmetrise_min(d: &mut [f64], n: usize) {
    const TILE: usize = 64;
    for i0 in (0..n).step_by(TILE) {
        for j0 in (i0..n).step_by(TILE) {
            for i in i0..(i0 + TILE).min(n) {
                for j in j0.max(i + 1)..(j0 + TILE).min(n) {
                    let m = d[i * n + j].min(d[j * n + i]);
                    d[i * n + j] = m;
                    d[j * n + i] = m;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::Error;
    use crate::rng::SplitMix64;

    /// `n` points uniform in the unit square, joined to their `k` nearest neighbours.
    fn square_cloud(n: usize, k: usize, seed: u64) -> (Vec<[f64; 2]>, Graph) {
        let mut rng = SplitMix64::new(seed);
        let pts: Vec<[f64; 2]> = (0..n).map(|_| [rng.next_f64(), rng.next_f64()]).collect();
        let dist = |a: [f64; 2], b: [f64; 2]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
        let mut edges = Vec::new();
        for i in 0..n {
            let mut near: Vec<(f64, usize)> =
                (0..n).filter(|&j| j != i).map(|j| (dist(pts[i], pts[j]), j)).collect();
            near.sort_by(|a, b| a.0.total_cmp(&b.0));
            for &(d, j) in &near[..k] {
                edges.push((i as u32, j as u32, d));
            }
        }
        let graph = Graph::from_edges(n, edges.into_iter());
        (pts, graph)
    }

    fn euclid(pts: &[[f64; 2]], i: usize, j: usize) -> f64 {
        ((pts[i][0] - pts[j][0]).powi(2) + (pts[i][1] - pts[j][1]).powi(2)).sqrt()
    }

    /// Arrival at `x` through the segment `w u` of a triangle with sides `|xu| = a`,
    /// `|xw| = b`, `|uw| = l`.
    fn crossing(a: f64, b: f64, l: f64, tu: f64, tw: f64) -> f64 {
        Corner::new(a, b, l).arrival(tu, tw, inverse_length(l))
    }

    #[test]
    fn segment_crossing_is_exact_for_a_plane_wave() {
        // A wave moving along +y: T(p) = p.y. u = (1, 0), w = (-1, 0), x = (0.3, 0.8).
        let (u, w, x) = ([1.0f64, 0.0], [-1.0f64, 0.0], [0.3f64, 0.8]);
        let d = |p: [f64; 2], q: [f64; 2]| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
        let t = crossing(d(x, u), d(x, w), d(u, w), u[1], w[1]);
        assert!((t - x[1]).abs() < 1e-12, "{t}");
        // A tilted wave T(p) = p . n with |n| = 1.
        let nrm = [0.6f64, 0.8];
        let tt = |p: [f64; 2]| p[0] * nrm[0] + p[1] * nrm[1] + 5.0;
        let t = crossing(d(x, u), d(x, w), d(u, w), tt(u), tt(w));
        assert!((t - tt(x)).abs() < 1e-12, "{t} vs {}", tt(x));
        // A wave along the segment crosses it at an end point: left to the edges.
        assert_eq!(crossing(1.0, 1.0, 2.0, 0.0, 2.0), f64::INFINITY);
        // Two samples at the same place: no segment to cross.
        assert_eq!(crossing(1.0, 1.0, 0.0, 0.0, 0.0), f64::INFINITY);
        assert_eq!(crossing(1.0, 1.0, 2.0, 0.0, f64::INFINITY), f64::INFINITY);
    }

    #[test]
    fn never_undercuts_the_euclidean_distance_in_a_convex_domain() {
        let (pts, g) = square_cloud(300, 8, 11);
        let sources: Vec<usize> = (0..g.n).step_by(7).collect();
        let fm = shortest_paths_fast_marching(&g, &sources).unwrap();
        for (r, &s) in sources.iter().enumerate() {
            for t in 0..g.n {
                assert!(fm[r * g.n + t] >= euclid(&pts, s, t) - 1e-12);
            }
        }
    }

    /// Mean and standard deviation of `d / euclidean` over pairs farther apart than `far`.
    fn excess(d: &[f64], pts: &[[f64; 2]], far: f64) -> (f64, f64) {
        let n = pts.len();
        let ratios: Vec<f64> = (0..n * n)
            .filter(|&p| euclid(pts, p / n, p % n) > far)
            .map(|p| d[p] / euclid(pts, p / n, p % n))
            .collect();
        let mean = ratios.iter().sum::<f64>() / ratios.len() as f64;
        let var = ratios.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / ratios.len() as f64;
        (mean - 1.0, var.sqrt())
    }

    #[test]
    fn is_closer_to_the_geodesic_than_edge_paths_and_never_longer() {
        // k = 15: most neighbour pairs are joined, so most of the cloud is covered by triangles.
        let (pts, g) = square_cloud(600, 15, 5);
        let n = g.n;
        let edge = crate::geodesic::all_pairs(&g).unwrap();
        let fm = all_pairs_fast_marching(&g).unwrap();
        for p in 0..n * n {
            assert!(
                fm[p] <= edge[p] + 1e-12,
                "fast marching {} longer than the edge path {}",
                fm[p],
                edge[p]
            );
            assert_eq!(fm[p], fm[(p % n) * n + p / n]);
        }
        // Edge paths overestimate, and by how much depends on where the samples lie; both the
        // bias and its spread (what makes an embedding wavy) shrink across triangles.
        let (bias_edge, spread_edge) = excess(&edge, &pts, 0.3);
        let (bias_fm, spread_fm) = excess(&fm, &pts, 0.3);
        assert!(bias_fm < 0.6 * bias_edge, "bias {bias_fm} vs {bias_edge}");
        assert!(spread_fm < 0.6 * spread_edge, "spread {spread_fm} vs {spread_edge}");
    }

    /// The search as first written, for reference: Dijkstra taking the nearest unsettled
    /// node by a linear scan, and at each settled `u`, for each unsettled neighbour `x`, every
    /// settled `w` joined to both, the triangle's shape worked out from its sides on the spot.
    fn reference(graph: &Graph, source: usize) -> Vec<f64> {
        let n = graph.n;
        let row = |a: usize| graph.indptr[a]..graph.indptr[a + 1];
        let weight =
            |a: usize, b: usize| row(a).find(|&p| graph.indices[p] as usize == b).map(|p| graph.weights[p]);
        let mut dist = vec![f64::INFINITY; n];
        let mut settled = vec![false; n];
        dist[source] = 0.0;
        while let Some(u) = (0..n)
            .filter(|&v| !settled[v] && dist[v].is_finite())
            .min_by(|&a, &b| dist[a].total_cmp(&dist[b]))
        {
            settled[u] = true;
            for p in row(u) {
                let x = graph.indices[p] as usize;
                if settled[x] {
                    continue;
                }
                let mut best = dist[u] + graph.weights[p];
                for q in row(x) {
                    let w = graph.indices[q] as usize;
                    if let (true, Some(l)) = (w != u && settled[w], weight(u, w)) {
                        best = best.min(crossing(graph.weights[p], graph.weights[q], l, dist[u], dist[w]));
                    }
                }
                dist[x] = dist[x].min(best);
            }
        }
        dist
    }

    #[test]
    fn matches_the_reference_search_for_any_source_list() {
        // A cloud with two hubs: node 0 has more neighbours than a bit mask holds, node 1
        // exactly as many, so both ways of finding a node's triangles are exercised.
        let (pts, cloud) = square_cloud(300, 8, 3);
        let mut edges: Vec<(u32, u32, f64)> = (0..cloud.n)
            .flat_map(|i| (cloud.indptr[i]..cloud.indptr[i + 1]).map(move |p| (i, p)))
            .map(|(i, p)| (i as u32, cloud.indices[p], cloud.weights[p]))
            .collect();
        let mut rng = SplitMix64::new(9);
        for hub in [0usize, 1] {
            let want = if hub == 0 { 90 } else { MASK_BITS };
            let mut joined: Vec<usize> =
                cloud.indices[cloud.indptr[hub]..cloud.indptr[hub + 1]].iter().map(|&v| v as usize).collect();
            while joined.len() < want {
                let v = 2 + (rng.next_u64() % (cloud.n as u64 - 2)) as usize;
                if !joined.contains(&v) {
                    joined.push(v);
                    edges.push((hub as u32, v as u32, euclid(&pts, hub, v)));
                }
            }
        }
        let g = Graph::from_edges(cloud.n, edges.into_iter());
        let degree = |u: usize| g.indptr[u + 1] - g.indptr[u];
        assert!(degree(0) > MASK_BITS && degree(1) == MASK_BITS);
        assert!((2..g.n).all(|u| degree(u) < MASK_BITS));
        let n = g.n;
        // Out of order, repeated, and not a multiple of the batch.
        let sources: Vec<usize> = (0..n).rev().chain([5, 5, 17]).collect();
        assert!(!sources.len().is_multiple_of(BATCH));
        let got = shortest_paths_fast_marching(&g, &sources).unwrap();
        for (r, &s) in sources.iter().enumerate() {
            let want = reference(&g, s);
            for (t, (&a, &b)) in got[r * n..(r + 1) * n].iter().zip(&want).enumerate() {
                assert!(b.is_finite() && (a - b).abs() <= 1e-12 * b, "source {s} node {t}: {a} vs {b}");
            }
        }
        // The triangles do shorten paths here, so the comparison has teeth.
        let edge = crate::geodesic::shortest_paths(&g, &sources[..1]).unwrap();
        assert!(got[..n].iter().zip(&edge).filter(|(a, b)| a < b).count() > n / 2);
    }

    #[test]
    fn the_counted_search_counts_every_row_and_changes_none() {
        let (_, g) = square_cloud(200, 8, 3);
        let sources: Vec<usize> = (0..g.n).rev().step_by(3).collect();
        let done = AtomicUsize::new(0);
        let counted = shortest_paths_fast_marching_counted(&g, &sources, &done).unwrap();
        assert_eq!(done.load(Ordering::Relaxed), sources.len());
        assert_eq!(counted, shortest_paths_fast_marching(&g, &sources).unwrap());
        let edges = AtomicUsize::new(0);
        let by_edges = crate::geodesic::shortest_paths_counted(&g, &sources, &edges).unwrap();
        assert_eq!(edges.load(Ordering::Relaxed), sources.len());
        assert_eq!(by_edges, crate::geodesic::shortest_paths(&g, &sources).unwrap());
    }

    #[test]
    fn errors_are_typed() {
        let g = Graph::from_edges(5, [(0u32, 1u32, 1.0), (1, 2, 1.0), (3, 4, 1.0)].into_iter());
        match all_pairs_fast_marching(&g) {
            Err(Error::Disconnected { component_sizes }) => assert_eq!(component_sizes, vec![3, 2]),
            other => panic!("expected Disconnected, got {other:?}"),
        }
        assert!(matches!(shortest_paths_fast_marching(&g, &[7]), Err(Error::InvalidArgument(_))));
        // Unreachable nodes stay infinite.
        let d = shortest_paths_fast_marching(&g, &[0]).unwrap();
        assert_eq!(d[..3], [0.0, 1.0, 2.0]);
        assert!(d[3].is_infinite() && d[4].is_infinite());
    }
}
