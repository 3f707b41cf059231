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

use rayon::prelude::*;

use crate::error::Result;
use crate::geodesic::{check_connected, check_sources, IndexedHeap, Relabelled};
use crate::graph::Graph;

/// A node `w` closing a triangle with a directed edge `u -> x`, with the triangle's shape
/// as the update through the segment `w u` needs it.
///
/// Along the line from `w` to `u`, `x`'s foot lies `foot` from `w` and `x` lies `height` off
/// the line; `u` and `w` are `1 / inv_len` apart.
#[derive(Clone, Copy)]
struct Corner {
    w: u32,
    foot: f64,
    height: f64,
    inv_len: f64,
}

impl Corner {
    /// From the triangle's sides: `x` lies `a` from `u` and `b` from `w`; `u`, `w` are `l`
    /// apart.
    fn new(w: u32, a: f64, b: f64, l: f64) -> Self {
        let foot = if l > 0.0 { (b * b - a * a + l * l) / (2.0 * l) } else { 0.0 };
        let height = (b * b - foot * foot).max(0.0).sqrt();
        let inv_len = if l > 0.0 { 1.0 / l } else { f64::INFINITY };
        Self { w, foot, height, inv_len }
    }

    /// Arrival time at `x` through the segment, given `u` reached at `tu` and `w` at `tw`;
    /// infinity when the best crossing is an end point (the plain edges cover those), or
    /// when `tw` is infinite.
    ///
    /// Crossing at `s` from `w` arrives at `tw + (tu - tw) s / l + |x - p(s)|`. With
    /// `slope = (tw - tu) / l`, its minimum lies at `s = foot + slope h / c`, `c = sqrt(1 -
    /// slope^2)`, and is `tw - slope foot + h c`: one square root, no division. The tests
    /// are combined into one select rather than branches, since which corner a front crosses
    /// is as good as random (measured in `docs/design-notes.md`).
    #[inline]
    fn arrival(&self, tu: f64, tw: f64) -> f64 {
        let slope = (tw - tu) * self.inv_len;
        let c = (1.0 - slope * slope).max(0.0).sqrt();
        // 0 < s < l, multiplied through by c / l > 0.
        let s_c = (self.foot * c + slope * self.height) * self.inv_len;
        let value = tw - slope * self.foot + self.height * c;
        // NaN (an infinite tw, a segment of length 0) fails every comparison.
        let crosses = (slope.abs() < 1.0) & (s_c > 0.0) & (s_c < c);
        if crosses {
            value
        } else {
            f64::INFINITY
        }
    }
}

/// For each directed edge `p = (u -> x)` of a graph, the corners that close a triangle with it.
struct Triangles {
    /// `entries[start[p]..start[p + 1]]` belong to edge `p` (CSR position).
    start: Vec<usize>,
    entries: Vec<Corner>,
}

impl Triangles {
    fn new(graph: &Graph) -> Self {
        let n = graph.n;
        // Per node u: for each of its edges, the triangles through it, in edge order.
        let per_node: Vec<(Vec<u32>, Vec<Corner>)> = (0..n)
            .into_par_iter()
            .map_init(
                || vec![f64::NAN; n],
                |weight_to_u, u| {
                    let edges = graph.indptr[u]..graph.indptr[u + 1];
                    for p in edges.clone() {
                        weight_to_u[graph.indices[p] as usize] = graph.weights[p];
                    }
                    let mut counts = Vec::with_capacity(edges.len());
                    let mut entries = Vec::new();
                    for p in edges.clone() {
                        let x = graph.indices[p] as usize;
                        let before = entries.len();
                        for q in graph.indptr[x]..graph.indptr[x + 1] {
                            let w = graph.indices[q] as usize;
                            let uw = weight_to_u[w];
                            if w != u && !uw.is_nan() {
                                entries.push(Corner::new(w as u32, graph.weights[p], graph.weights[q], uw));
                            }
                        }
                        counts.push((entries.len() - before) as u32);
                    }
                    for p in edges {
                        weight_to_u[graph.indices[p] as usize] = f64::NAN;
                    }
                    (counts, entries)
                },
            )
            .collect();
        let mut start = Vec::with_capacity(graph.indices.len() + 1);
        start.push(0);
        let mut entries = Vec::with_capacity(per_node.iter().map(|(_, e)| e.len()).sum());
        for (counts, e) in per_node {
            for c in counts {
                start.push(start.last().copied().unwrap_or(0) + c as usize);
            }
            entries.extend(e);
        }
        Self { start, entries }
    }
}

/// Single-source search with triangle updates into `dist`, reusing `heap` and `settled`.
fn march_into(
    graph: &Graph,
    triangles: &Triangles,
    source: usize,
    dist: &mut [f64],
    settled: &mut [bool],
    heap: &mut IndexedHeap,
) {
    dist.fill(f64::INFINITY);
    settled.fill(false);
    heap.reset(graph.n);
    dist[source] = 0.0;
    heap.push_or_decrease(source as u32, dist);
    while let Some(node) = heap.pop(dist) {
        let u = node as usize;
        settled[u] = true;
        let tu = dist[u];
        for p in graph.indptr[u]..graph.indptr[u + 1] {
            let x = graph.indices[p] as usize;
            if settled[x] {
                continue;
            }
            let mut best = tu + graph.weights[p];
            for corner in &triangles.entries[triangles.start[p]..triangles.start[p + 1]] {
                let w = corner.w as usize;
                let tw = if settled[w] { dist[w] } else { f64::INFINITY };
                best = best.min(corner.arrival(tu, tw));
            }
            if best < dist[x] {
                dist[x] = best;
                heap.push_or_decrease(x as u32, dist);
            }
        }
    }
}

/// Distances from each of `sources` to every node, reaching nodes across the graph's
/// triangles as well as along its edges: row-major `sources.len() x n`, `f64::INFINITY`
/// where a node cannot be reached.
///
/// Unlike edge paths these are not symmetric: `d(s, t)` and `d(t, s)` are two estimates of
/// the same geodesic. [`all_pairs_fast_marching`] keeps the smaller.
///
/// # Errors
/// [`Error::InvalidArgument`] if a source is out of range; the graph's own checks.
pub fn shortest_paths_fast_marching(graph: &Graph, sources: &[usize]) -> Result<Vec<f64>> {
    check_sources(graph, sources)?;
    let n = graph.n;
    let mut out = vec![0.0f64; sources.len() * n];
    if n == 0 {
        return Ok(out);
    }
    let local = Relabelled::new(graph);
    let triangles = Triangles::new(&local.graph);
    let scratch = || (IndexedHeap::default(), vec![0.0f64; n], vec![false; n]);
    out.par_chunks_mut(n).zip(sources).for_each_init(scratch, |(heap, dist, settled), (row, &s)| {
        march_into(&local.graph, &triangles, local.new_id[s] as usize, dist, settled, heap);
        for (o, &v) in row.iter_mut().zip(&local.new_id) {
            *o = dist[v as usize];
        }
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

    #[test]
    fn segment_crossing_is_exact_for_a_plane_wave() {
        // A wave moving along +y: T(p) = p.y. u = (1, 0), w = (-1, 0), x = (0.3, 0.8).
        let (u, w, x) = ([1.0f64, 0.0], [-1.0f64, 0.0], [0.3f64, 0.8]);
        let d = |p: [f64; 2], q: [f64; 2]| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
        let t = Corner::new(0, d(x, u), d(x, w), d(u, w)).arrival(u[1], w[1]);
        assert!((t - x[1]).abs() < 1e-12, "{t}");
        // A tilted wave T(p) = p . n with |n| = 1.
        let nrm = [0.6f64, 0.8];
        let tt = |p: [f64; 2]| p[0] * nrm[0] + p[1] * nrm[1] + 5.0;
        let t = Corner::new(0, d(x, u), d(x, w), d(u, w)).arrival(tt(u), tt(w));
        assert!((t - tt(x)).abs() < 1e-12, "{t} vs {}", tt(x));
        // A wave along the segment crosses it at an end point: left to the edges.
        assert_eq!(Corner::new(0, 1.0, 1.0, 2.0).arrival(0.0, 2.0), f64::INFINITY);
        // Two samples at the same place: no segment to cross.
        assert_eq!(Corner::new(0, 1.0, 1.0, 0.0).arrival(0.0, 0.0), f64::INFINITY);
        assert_eq!(Corner::new(0, 1.0, 1.0, 2.0).arrival(0.0, f64::INFINITY), f64::INFINITY);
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
