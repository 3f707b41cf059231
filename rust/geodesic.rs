//! Geodesic distances on the neighbourhood graph: Dijkstra from many sources at once
//! (paper, section III: "distances between any two distal images can now be computed via a
//! path on the edges connecting near neighbors").
//!
//! Each source is an independent single-source search, so the sources are shared among rayon
//! threads and every thread writes its own output rows. The same kernel takes any list of
//! sources, which is what landmark Isomap needs.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::knn::Graph;

#[derive(Copy, Clone, PartialEq)]
struct Frontier {
    dist: f64,
    node: u32,
}

impl Eq for Frontier {}

impl Ord for Frontier {
    // Reversed, so that std's max-heap pops the nearest node first.
    fn cmp(&self, other: &Self) -> Ordering {
        other.dist.total_cmp(&self.dist).then_with(|| other.node.cmp(&self.node))
    }
}

impl PartialOrd for Frontier {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// Single-source Dijkstra into `dist` (length `n`), reusing `heap`'s allocation.
fn dijkstra_into(graph: &Graph, source: usize, dist: &mut [f64], heap: &mut BinaryHeap<Frontier>) {
    dist.fill(f64::INFINITY);
    heap.clear();
    dist[source] = 0.0;
    heap.push(Frontier { dist: 0.0, node: source as u32 });
    while let Some(Frontier { dist: du, node }) = heap.pop() {
        let u = node as usize;
        if du > dist[u] {
            continue; // a stale entry: u was settled through a shorter path already
        }
        let (lo, hi) = (graph.indptr[u], graph.indptr[u + 1]);
        for (&v, &w) in graph.indices[lo..hi].iter().zip(&graph.weights[lo..hi]) {
            let alt = du + w;
            if alt < dist[v as usize] {
                dist[v as usize] = alt;
                heap.push(Frontier { dist: alt, node: v });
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
        let mut heap = BinaryHeap::new();
        for (row, &s) in out.chunks_mut(n).zip(sources) {
            dijkstra_into(graph, s, row, &mut heap);
        }
    } else {
        out.par_chunks_mut(n)
            .zip(sources.par_iter())
            .for_each_init(BinaryHeap::new, |heap, (row, &s)| dijkstra_into(graph, s, row, heap));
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
