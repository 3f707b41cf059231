//! The neighbourhood graph: an undirected weighted graph in compressed sparse row form, built
//! from the k-NN search ([`crate::knn`]) or from edges handed in, and its connected components.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::knn::Neighbours;

/// An undirected weighted graph in compressed sparse row form, both directions stored.
#[derive(Debug, Clone, PartialEq)]
pub struct Graph {
    pub n: usize,
    pub indptr: Vec<usize>,
    pub indices: Vec<u32>,
    pub weights: Vec<f64>,
}

impl Graph {
    /// Builds the symmetric graph from directed edges `(i, j, w)`; an edge seen twice keeps its
    /// smaller weight, self-loops are dropped.
    pub fn from_edges(n: usize, edges: impl Iterator<Item = (u32, u32, f64)> + Clone) -> Self {
        let mut degree = vec![0usize; n];
        for (i, j, _) in edges.clone() {
            if i != j {
                degree[i as usize] += 1;
                degree[j as usize] += 1;
            }
        }
        let mut start = vec![0usize; n + 1];
        for i in 0..n {
            start[i + 1] = start[i] + degree[i];
        }
        let mut fill = start.clone();
        let mut adj = vec![(0u32, 0.0f64); start[n]];
        for (i, j, w) in edges {
            if i != j {
                adj[fill[i as usize]] = (j, w);
                fill[i as usize] += 1;
                adj[fill[j as usize]] = (i, w);
                fill[j as usize] += 1;
            }
        }
        // Sort and de-duplicate each row; the union of i->j and j->i is the symmetric k-NN graph.
        let rows: Vec<Vec<(u32, f64)>> = start
            .par_windows(2)
            .map(|w| {
                let mut row = adj[w[0]..w[1]].to_vec();
                row.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
                row.dedup_by_key(|e| e.0);
                row
            })
            .collect();
        let mut indptr = Vec::with_capacity(n + 1);
        indptr.push(0);
        let mut indices = Vec::new();
        let mut weights = Vec::new();
        for row in rows {
            for (j, w) in row {
                indices.push(j);
                weights.push(w);
            }
            indptr.push(indices.len());
        }
        Graph { n, indptr, indices, weights }
    }

    /// The symmetric (union) k-NN graph with euclidean edge weights.
    pub fn from_neighbours(nb: &Neighbours) -> Self {
        let k = nb.k;
        let edges = (0..nb.n).flat_map(move |i| {
            (0..k).map(move |t| (i as u32, nb.indices[i * k + t], nb.distances[i * k + t]))
        });
        Self::from_edges(nb.n, edges)
    }

    /// Checks a graph handed in from outside: monotone `indptr`, indices in range, weights
    /// finite and non-negative.
    pub fn validate(&self) -> Result<()> {
        if self.indptr.len() != self.n + 1 || self.indptr[0] != 0 {
            return Err(Error::Shape(format!(
                "indptr must have n + 1 = {} entries starting at 0",
                self.n + 1
            )));
        }
        if self.indptr.windows(2).any(|w| w[0] > w[1]) || self.indptr[self.n] != self.indices.len() {
            return Err(Error::Shape("indptr must be non-decreasing and end at len(indices)".into()));
        }
        if self.indices.len() != self.weights.len() {
            return Err(Error::Shape("indices and weights differ in length".into()));
        }
        if self.indices.iter().any(|&j| j as usize >= self.n) {
            return Err(Error::InvalidArgument(format!("a neighbour index is out of range 0..{}", self.n)));
        }
        if self.weights.iter().any(|w| !w.is_finite() || *w < 0.0) {
            return Err(Error::NonFinite("edge weights must be finite and non-negative".into()));
        }
        Ok(())
    }

    /// Connected-component label of every node; components numbered by decreasing size
    /// (ties by smallest member), so label 0 is the largest.
    pub fn components(&self) -> Vec<u32> {
        let mut parent: Vec<u32> = (0..self.n as u32).collect();
        fn find(parent: &mut [u32], mut a: u32) -> u32 {
            while parent[a as usize] != a {
                parent[a as usize] = parent[parent[a as usize] as usize];
                a = parent[a as usize];
            }
            a
        }
        for i in 0..self.n {
            for &j in &self.indices[self.indptr[i]..self.indptr[i + 1]] {
                let (ri, rj) = (find(&mut parent, i as u32), find(&mut parent, j));
                if ri != rj {
                    parent[ri.max(rj) as usize] = ri.min(rj);
                }
            }
        }
        let roots: Vec<u32> = (0..self.n as u32).map(|i| find(&mut parent, i)).collect();
        let mut size = vec![0usize; self.n];
        for &r in &roots {
            size[r as usize] += 1;
        }
        let mut order: Vec<u32> =
            (0..self.n as u32).filter(|&r| size[r as usize] > 0 && roots[r as usize] == r).collect();
        order.sort_by(|a, b| size[*b as usize].cmp(&size[*a as usize]).then(a.cmp(b)));
        let mut label = vec![0u32; self.n];
        for (l, &r) in order.iter().enumerate() {
            label[r as usize] = l as u32;
        }
        roots.iter().map(|&r| label[r as usize]).collect()
    }
}

/// Sizes of the components given their labels, largest first.
pub fn component_sizes(labels: &[u32]) -> Vec<usize> {
    let n_comp = labels.iter().map(|&l| l as usize + 1).max().unwrap_or(0);
    let mut sizes = vec![0usize; n_comp];
    for &l in labels {
        sizes[l as usize] += 1;
    }
    sizes.sort_unstable_by(|a, b| b.cmp(a));
    sizes
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn graph_is_symmetric_union_and_components_are_found() {
        // Two clusters far apart on a line.
        let x: Vec<f32> = vec![0.0, 1.0, 2.0, 100.0, 101.0];
        let nb = crate::knn::knn(&x, 5, 1, 1, 512).unwrap();
        let g = Graph::from_neighbours(&nb);
        g.validate().unwrap();
        for i in 0..g.n {
            for p in g.indptr[i]..g.indptr[i + 1] {
                let j = g.indices[p] as usize;
                assert!(g.indices[g.indptr[j]..g.indptr[j + 1]].contains(&(i as u32)));
            }
        }
        let labels = g.components();
        assert_eq!(labels, vec![0, 0, 0, 1, 1]);
        assert_eq!(component_sizes(&labels), vec![3, 2]);
    }

    #[test]
    fn duplicate_edges_keep_the_smaller_weight_and_self_loops_are_dropped() {
        let g = Graph::from_edges(3, [(0u32, 1u32, 2.0), (1, 0, 1.5), (2, 2, 1.0)].into_iter());
        g.validate().unwrap();
        assert_eq!(g.indptr, vec![0, 1, 2, 2]);
        assert_eq!(g.indices, vec![1, 0]);
        assert_eq!(g.weights, vec![1.5, 1.5]);
        assert_eq!(g.components(), vec![0, 0, 1]);
    }

    #[test]
    fn a_graph_from_outside_is_validated() {
        let g = Graph { n: 2, indptr: vec![0, 1, 1], indices: vec![5], weights: vec![1.0] };
        assert!(matches!(g.validate(), Err(Error::InvalidArgument(_))));
        let g = Graph { n: 2, indptr: vec![0, 2, 1], indices: vec![1], weights: vec![1.0] };
        assert!(matches!(g.validate(), Err(Error::Shape(_))));
        let g = Graph { n: 2, indptr: vec![0, 1, 1], indices: vec![1], weights: vec![-1.0] };
        assert!(matches!(g.validate(), Err(Error::NonFinite(_))));
    }
}
