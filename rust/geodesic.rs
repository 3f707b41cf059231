//! Geodesic distances on the neighbourhood graph: Dijkstra from many sources at once
//! (paper, section III: "distances between any two distal images can now be computed via a
//! path on the edges connecting near neighbors").
//!
//! Each source is an independent single-source search, so the sources are shared among rayon
//! threads and every thread writes its own output rows. The same kernel takes any list of
//! sources, which is what landmark Isomap needs.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::knn::Graph;

const ABSENT: u32 = u32::MAX;
const ARITY: usize = 4;

/// A 4-ary min-heap of node ids keyed by their tentative distance, with each node's position
/// so that a shorter path found later moves the node up instead of adding a stale copy.
///
/// On k-NN graphs this halves the heap traffic of std's lazy `BinaryHeap`: every node enters
/// once, and the wider nodes make the tree shallower.
#[derive(Default)]
struct IndexedHeap {
    nodes: Vec<u32>,
    pos: Vec<u32>,
}

impl IndexedHeap {
    fn reset(&mut self, n: usize) {
        self.nodes.clear();
        self.pos.clear();
        self.pos.resize(n, ABSENT);
    }

    /// Inserts `v`, or moves it up after its key `dist[v]` decreased.
    #[inline]
    fn push_or_decrease(&mut self, v: u32, dist: &[f64]) {
        let at = match self.pos[v as usize] {
            ABSENT => {
                self.nodes.push(v);
                self.nodes.len() - 1
            }
            p => p as usize,
        };
        self.sift_up(at, v, dist);
    }

    #[inline]
    fn sift_up(&mut self, mut at: usize, v: u32, dist: &[f64]) {
        let key = dist[v as usize];
        while at > 0 {
            let parent = (at - 1) / ARITY;
            let up = self.nodes[parent];
            if dist[up as usize] <= key {
                break;
            }
            self.nodes[at] = up;
            self.pos[up as usize] = at as u32;
            at = parent;
        }
        self.nodes[at] = v;
        self.pos[v as usize] = at as u32;
    }

    /// Removes and returns the node of smallest key.
    #[inline]
    fn pop(&mut self, dist: &[f64]) -> Option<u32> {
        let top = *self.nodes.first()?;
        let last = self.nodes.pop().expect("heap is not empty");
        self.pos[top as usize] = ABSENT;
        if self.nodes.is_empty() {
            return Some(top);
        }
        // Sift the last node down from the root (the "hole" method: one write per level).
        let key = dist[last as usize];
        let len = self.nodes.len();
        let mut at = 0usize;
        loop {
            let first = at * ARITY + 1;
            if first >= len {
                break;
            }
            let end = (first + ARITY).min(len);
            let mut best = first;
            let mut best_key = dist[self.nodes[first] as usize];
            for c in first + 1..end {
                let k = dist[self.nodes[c] as usize];
                if k < best_key {
                    best = c;
                    best_key = k;
                }
            }
            if best_key >= key {
                break;
            }
            let child = self.nodes[best];
            self.nodes[at] = child;
            self.pos[child as usize] = at as u32;
            at = best;
        }
        self.nodes[at] = last;
        self.pos[last as usize] = at as u32;
        Some(top)
    }
}

/// Single-source Dijkstra into `dist` (length `n`), reusing `heap`'s allocation.
fn dijkstra_into(graph: &Graph, source: usize, dist: &mut [f64], heap: &mut IndexedHeap) {
    dist.fill(f64::INFINITY);
    heap.reset(graph.n);
    dist[source] = 0.0;
    heap.push_or_decrease(source as u32, dist);
    while let Some(node) = heap.pop(dist) {
        let u = node as usize;
        let du = dist[u];
        let (lo, hi) = (graph.indptr[u], graph.indptr[u + 1]);
        for (&v, &w) in graph.indices[lo..hi].iter().zip(&graph.weights[lo..hi]) {
            let alt = du + w;
            // Settled nodes never pass this test: weights are non-negative, so alt >= dist[v].
            if alt < dist[v as usize] {
                dist[v as usize] = alt;
                heap.push_or_decrease(v, dist);
            }
        }
    }
}

/// Shortest-path distances from each of `sources` to every node: row-major
/// `sources.len() x n`, `f64::INFINITY` where a node cannot be reached.
///
/// # Errors
/// [`Error::InvalidArgument`] if a source is out of range; the graph's own checks
/// ([`Graph::validate`]).
///
/// # Example
/// ```
/// use _core::knn::Graph;
/// let g = Graph::from_edges(3, [(0u32, 1u32, 1.0f64), (1, 2, 2.0)].into_iter());
/// let d = _core::geodesic::shortest_paths(&g, &[0, 2]).unwrap();
/// assert_eq!(d, vec![0.0, 1.0, 3.0, 3.0, 2.0, 0.0]);
/// ```
pub fn shortest_paths(graph: &Graph, sources: &[usize]) -> Result<Vec<f64>> {
    graph.validate()?;
    let n = graph.n;
    if let Some(&bad) = sources.iter().find(|&&s| s >= n) {
        return Err(Error::InvalidArgument(format!("source {bad} is out of range 0..{n}")));
    }
    let mut out = vec![0.0f64; sources.len() * n];
    if n == 0 {
        return Ok(out);
    }
    if sources.len() * n < crate::distance::PARALLEL_THRESHOLD {
        let mut heap = IndexedHeap::default();
        for (row, &s) in out.chunks_mut(n).zip(sources) {
            dijkstra_into(graph, s, row, &mut heap);
        }
    } else {
        out.par_chunks_mut(n)
            .zip(sources.par_iter())
            .for_each_init(IndexedHeap::default, |heap, (row, &s)| dijkstra_into(graph, s, row, heap));
    }
    Ok(out)
}

/// All-pairs geodesic distances, `n x n`, failing if the graph is disconnected.
///
/// # Errors
/// [`Error::Disconnected`] with the component sizes, as well as those of [`shortest_paths`].
pub fn all_pairs(graph: &Graph) -> Result<Vec<f64>> {
    graph.validate()?;
    let labels = graph.components();
    if labels.iter().any(|&l| l != 0) {
        return Err(Error::Disconnected { component_sizes: crate::knn::component_sizes(&labels) });
    }
    let sources: Vec<usize> = (0..graph.n).collect();
    shortest_paths(graph, &sources)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    /// Floyd-Warshall: the O(n^3) textbook reference.
    fn floyd(graph: &Graph) -> Vec<f64> {
        let n = graph.n;
        let mut d = vec![f64::INFINITY; n * n];
        for i in 0..n {
            d[i * n + i] = 0.0;
            for p in graph.indptr[i]..graph.indptr[i + 1] {
                let j = graph.indices[p] as usize;
                d[i * n + j] = d[i * n + j].min(graph.weights[p]);
            }
        }
        for m in 0..n {
            for i in 0..n {
                for j in 0..n {
                    let alt = d[i * n + m] + d[m * n + j];
                    if alt < d[i * n + j] {
                        d[i * n + j] = alt;
                    }
                }
            }
        }
        d
    }

    fn random_graph(n: usize, edges: usize, seed: u64) -> Graph {
        let mut rng = SplitMix64::new(seed);
        let e: Vec<(u32, u32, f64)> = (0..edges)
            .map(|_| {
                let i = (rng.next_u64() % n as u64) as u32;
                let j = (rng.next_u64() % n as u64) as u32;
                (i, j, rng.next_f64() * 10.0)
            })
            .collect();
        Graph::from_edges(n, e.into_iter())
    }

    #[test]
    fn matches_floyd_warshall() {
        for (n, e, seed) in [(1, 0, 0), (10, 5, 1), (60, 150, 2), (200, 900, 3)] {
            let g = random_graph(n, e, seed);
            let sources: Vec<usize> = (0..n).collect();
            let got = shortest_paths(&g, &sources).unwrap();
            let want = floyd(&g);
            for (a, b) in got.iter().zip(&want) {
                assert!(a == b || (a - b).abs() < 1e-9, "{a} vs {b}");
            }
        }
    }

    #[test]
    fn disconnected_graph_reports_sizes() {
        let g = Graph::from_edges(5, [(0u32, 1u32, 1.0), (1, 2, 1.0), (3, 4, 1.0)].into_iter());
        match all_pairs(&g) {
            Err(Error::Disconnected { component_sizes }) => assert_eq!(component_sizes, vec![3, 2]),
            other => panic!("expected Disconnected, got {other:?}"),
        }
        assert!(matches!(shortest_paths(&g, &[7]), Err(Error::InvalidArgument(_))));
    }
}
