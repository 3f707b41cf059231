//! Geodesic distances on the neighbourhood graph: Dijkstra from many sources at once
//! (paper, section III: "distances between any two distal images can now be computed via a
//! path on the edges connecting near neighbors").
//!
//! Each source is an independent single-source search, so the sources are shared among rayon
//! threads and every thread writes its own output rows. The same kernel takes any list of
//! sources, which is what landmark Isomap needs.

use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::prelude::*;

use crate::alloc::filled;
use crate::error::{Error, Result};
use crate::graph::Graph;

const ABSENT: u32 = u32::MAX;
const ARITY: usize = 4;

/// A 4-ary min-heap of node ids keyed by their tentative distance, with each node's position
/// so that a shorter path found later moves the node up instead of adding a stale copy.
///
/// On k-NN graphs this halves the heap traffic of std's lazy `BinaryHeap`: every node enters
/// once, and the wider nodes make the tree shallower.
#[derive(Default)]
pub(crate) struct IndexedHeap {
    nodes: Vec<u32>,
    pos: Vec<u32>,
}

impl IndexedHeap {
    pub(crate) fn reset(&mut self, n: usize) {
        self.nodes.clear();
        self.pos.clear();
        self.pos.resize(n, ABSENT);
    }

    /// Inserts `v`, or moves it up after its key `dist[v]` decreased.
    #[inline]
    pub(crate) fn push_or_decrease(&mut self, v: u32, dist: &[f64]) {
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
    pub(crate) fn pop(&mut self, dist: &[f64]) -> Option<u32> {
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

/// The graph with its nodes numbered in breadth-first order.
///
/// A Dijkstra wave sweeps the graph outwards; in breadth-first numbering the nodes it
/// settles one after another, their adjacency rows and their distances lie close together in
/// memory, where sample order scatters them.
pub(crate) struct Relabelled {
    pub(crate) graph: Graph,
    /// `new_id[old]`.
    pub(crate) new_id: Vec<u32>,
}

impl Relabelled {
    pub(crate) fn new(graph: &Graph) -> Self {
        let n = graph.n;
        let mut new_id = vec![ABSENT; n];
        let mut order = Vec::with_capacity(n);
        for root in 0..n {
            if new_id[root] != ABSENT {
                continue;
            }
            new_id[root] = order.len() as u32;
            order.push(root);
            let mut head = order.len() - 1;
            while head < order.len() {
                let u = order[head];
                head += 1;
                for &v in &graph.indices[graph.indptr[u]..graph.indptr[u + 1]] {
                    if new_id[v as usize] == ABSENT {
                        new_id[v as usize] = order.len() as u32;
                        order.push(v as usize);
                    }
                }
            }
        }
        let mut indptr = Vec::with_capacity(n + 1);
        indptr.push(0);
        let mut indices = Vec::with_capacity(graph.indices.len());
        let mut weights = Vec::with_capacity(graph.weights.len());
        for &u in &order {
            for p in graph.indptr[u]..graph.indptr[u + 1] {
                indices.push(new_id[graph.indices[p] as usize]);
                weights.push(graph.weights[p]);
            }
            indptr.push(indices.len());
        }
        Self { graph: Graph { n, indptr, indices, weights }, new_id }
    }
}

/// Which rows need a search of their own: `true` for a row derived from its neighbours'.
///
/// The first edge of a shortest path out of `s` leads to a neighbour `u`, so
/// `d(s, v) = min_u (w(s, u) + d(u, v))`: once every neighbour's row is known, row `s` costs
/// one vectorised pass per edge instead of a Dijkstra. A source qualifies when all its
/// neighbours are searched sources, so the derived ones form an independent set; taking the
/// lowest degrees first makes it large (about 14% of the nodes of a k = 10 graph) and its
/// rows cheap.
fn derived_rows(graph: &Graph, sources: &[usize]) -> Vec<bool> {
    let n = graph.n;
    let mut row_of = vec![ABSENT; n];
    for (r, &s) in sources.iter().enumerate().rev() {
        row_of[s] = r as u32; // a repeated source: its first row stands for it, later copies are searched
    }
    let degree = |s: usize| graph.indptr[s + 1] - graph.indptr[s];
    let mut order: Vec<usize> = (0..n).filter(|&s| row_of[s] != ABSENT).collect();
    order.sort_by_key(|&s| (degree(s), s));
    let mut derived = vec![false; sources.len()];
    for s in order {
        let neighbours = &graph.indices[graph.indptr[s]..graph.indptr[s + 1]];
        // Every neighbour searched: a source, and not derived itself (the graph is
        // symmetric, so this also keeps the derived nodes independent).
        if neighbours.iter().all(|&u| row_of[u as usize] != ABSENT && !derived[row_of[u as usize] as usize]) {
            derived[row_of[s] as usize] = true;
        }
    }
    derived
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
/// use _core::graph::Graph;
/// let g = Graph::from_edges(3, [(0u32, 1u32, 1.0f64), (1, 2, 2.0)].into_iter());
/// let d = _core::geodesic::shortest_paths(&g, &[0, 2]).unwrap();
/// assert_eq!(d, vec![0.0, 1.0, 3.0, 3.0, 2.0, 0.0]);
/// ```
pub fn shortest_paths(graph: &Graph, sources: &[usize]) -> Result<Vec<f64>> {
    shortest_paths_counted(graph, sources, &AtomicUsize::new(0))
}

/// [`shortest_paths`], adding to `done` the rows finished as they finish, so that another
/// thread can show the progress of a long search.
///
/// # Errors
/// As [`shortest_paths`].
pub fn shortest_paths_counted(graph: &Graph, sources: &[usize], done: &AtomicUsize) -> Result<Vec<f64>> {
    check_sources(graph, sources)?;
    let n = graph.n;
    let mut out = filled(sources.len(), n, 0.0f64, "geodesic distances")?;
    if n == 0 {
        return Ok(out);
    }
    let derived = derived_rows(graph, sources);
    let (mut searched, mut rest): (Vec<_>, Vec<_>) =
        out.chunks_mut(n).enumerate().partition(|(r, _)| !derived[*r]);
    let local = Relabelled::new(graph);
    let search = |(heap, dist): &mut (IndexedHeap, Vec<f64>), (r, row): &mut (usize, &mut [f64])| {
        dist.resize(n, 0.0);
        dijkstra_into(&local.graph, local.new_id[sources[*r]] as usize, dist, heap);
        for (o, &v) in row.iter_mut().zip(&local.new_id) {
            *o = dist[v as usize];
        }
        done.fetch_add(1, Ordering::Relaxed);
    };
    let scratch = || (IndexedHeap::default(), Vec::new());
    if sources.len() * n < crate::distance::PARALLEL_THRESHOLD {
        let mut state = scratch();
        searched.iter_mut().for_each(|row| search(&mut state, row));
    } else {
        searched.par_iter_mut().for_each_init(scratch, search);
    }
    // Derived rows read their neighbours' finished rows.
    let mut finished: Vec<Option<&[f64]>> = vec![None; n];
    for (r, row) in &searched {
        finished[sources[*r]].get_or_insert(&**row);
    }
    rest.par_iter_mut().for_each(|(r, row)| {
        let s = sources[*r];
        row.fill(f64::INFINITY);
        for p in graph.indptr[s]..graph.indptr[s + 1] {
            let (u, w) = (graph.indices[p] as usize, graph.weights[p]);
            let via = finished[u].expect("a derived row's neighbours are searched");
            for (o, &d) in row.iter_mut().zip(via) {
                *o = o.min(w + d);
            }
        }
        row[s] = 0.0;
    });
    done.fetch_add(rest.len(), Ordering::Relaxed);
    Ok(out)
}

/// All-pairs geodesic distances, `n x n`, failing if the graph is disconnected.
///
/// # Errors
/// [`Error::Disconnected`] with the component sizes, as well as those of [`shortest_paths`].
pub fn all_pairs(graph: &Graph) -> Result<Vec<f64>> {
    check_connected(graph)?;
    let sources: Vec<usize> = (0..graph.n).collect();
    shortest_paths(graph, &sources)
}

/// The graph's own checks, and every source in range.
pub(crate) fn check_sources(graph: &Graph, sources: &[usize]) -> Result<()> {
    graph.validate()?;
    match sources.iter().find(|&&s| s >= graph.n) {
        Some(&bad) => Err(Error::InvalidArgument(format!("source {bad} is out of range 0..{}", graph.n))),
        None => Ok(()),
    }
}

/// The graph's own checks, and one connected component.
pub(crate) fn check_connected(graph: &Graph) -> Result<()> {
    graph.validate()?;
    let labels = graph.components();
    if labels.iter().any(|&l| l != 0) {
        return Err(Error::Disconnected { component_sizes: crate::graph::component_sizes(&labels) });
    }
    Ok(())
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
    fn derived_rows_match_searched_ones_for_any_source_list() {
        let g = random_graph(120, 400, 7);
        let want = floyd(&g);
        let n = g.n;
        let all: Vec<usize> = (0..n).collect();
        assert!(derived_rows(&g, &all).iter().filter(|&&d| d).count() > 5, "the test must derive rows");
        // Every other node; repeated sources; a reversed list with an isolated node's row.
        let evens: Vec<usize> = (0..n).step_by(2).collect();
        let repeated: Vec<usize> = (0..n).chain(0..10).collect();
        let reversed: Vec<usize> = (0..n).rev().collect();
        for sources in [all, evens, repeated, reversed] {
            let derived = derived_rows(&g, &sources);
            let got = shortest_paths(&g, &sources).unwrap();
            for (r, &s) in sources.iter().enumerate() {
                if derived[r] {
                    let nb = &g.indices[g.indptr[s]..g.indptr[s + 1]];
                    assert!(nb.iter().all(|&u| sources.contains(&(u as usize))));
                }
                for v in 0..n {
                    let (a, b) = (got[r * n + v], want[s * n + v]);
                    assert!(a == b || (a - b).abs() < 1e-9, "source {s} node {v}: {a} vs {b}");
                }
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
