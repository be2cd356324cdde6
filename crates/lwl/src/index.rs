//! A k-d tree over the scaled input columns of a [`Memory`], returning exactly the rows a
//! brute-force scan returns.
//!
//! The tree (kiddo's immutable k-d tree) stores `u = x_c · s` for the input columns `c` and
//! scales `s`. kiddo's dimension is a compile-time constant, so a run-time dimension `n` is
//! dispatched to the smallest supported `K ≥ n` (1–8, 12, 16, 24, 32) with the unused
//! coordinates set to zero, which leaves squared Euclidean distances unchanged.
//!
//! Exactness: the tree's own distance `Σ(u_r − u_q)²` rounds differently from the base
//! distance `q₀ = Σ((x_r − x_q)·s)²` of [`Memory::base_distance`]. The tree is therefore
//! asked for a slightly larger radius (a relative and an absolute slack far above the
//! rounding error), and every candidate is re-tested with `q₀ < radius₀` by the same
//! function the brute-force scan uses; results are then put in storage order. Rows added
//! after the tree was built (the *tail*) are scanned by brute force.

use crate::memory::{Memory, Neighbour};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use std::sync::Arc;

/// Largest input dimension the tree supports.
pub const MAX_TREE_DIM: usize = 32;

macro_rules! trees {
    ($($var:ident = $k:literal),*) => {
        #[derive(Debug)]
        enum Tree { $($var(ImmutableKdTree<f64, $k>)),* }

        impl Tree {
            fn build(points: &[f64], dim: usize) -> Option<Tree> {
                $(if dim <= $k { return build_k::<$k>(points, dim).map(Tree::$var); })*
                None
            }

            fn visit(&self, query: &[f64], radius: f64, f: &mut dyn FnMut(usize)) {
                match self { $(Tree::$var(t) => visit_k::<$k>(t, query, radius, f)),* }
            }
        }
    };
}

trees!(
    K1 = 1,
    K2 = 2,
    K3 = 3,
    K4 = 4,
    K5 = 5,
    K6 = 6,
    K7 = 7,
    K8 = 8,
    K12 = 12,
    K16 = 16,
    K24 = 24,
    K32 = 32
);

fn build_k<const K: usize>(points: &[f64], dim: usize) -> Option<ImmutableKdTree<f64, K>> {
    let pts: Vec<[f64; K]> = points
        .chunks_exact(dim)
        .map(|p| {
            let mut a = [0.0; K];
            a[..dim].copy_from_slice(p);
            a
        })
        .collect();
    ImmutableKdTree::new_from_slice(&pts).ok()
}

fn visit_k<const K: usize>(
    tree: &ImmutableKdTree<f64, K>,
    query: &[f64],
    radius: f64,
    f: &mut dyn FnMut(usize),
) {
    let mut q = [0.0; K];
    q[..query.len()].copy_from_slice(query);
    tree.query(&q).within::<SquaredEuclidean<f64>>(radius).unsorted().visit(|r| f(r.item as usize));
}

/// A spatial index of the rows `0..n_indexed()` of a memory for one choice of input
/// columns and scales.
///
/// ```
/// use lwl::index::SpatialIndex;
/// use lwl::memory::Memory;
/// let mut m = Memory::new(2, 1);
/// for i in 0..100 {
///     let x = [(i % 10) as f64, (i / 10) as f64];
///     m.add(&x, &[0.0]).unwrap();
/// }
/// let idx = SpatialIndex::build(&m, &[0, 1], &[1.0, 1.0]).unwrap();
/// let (mut fast, mut slow) = (Vec::new(), Vec::new());
/// idx.neighbours(&m, &[4.2, 5.1], 2.0, &mut fast);
/// m.scan(0..m.len(), &[0, 1], &[1.0, 1.0], &[4.2, 5.1], 2.0, &mut slow);
/// assert_eq!(fast, slow);
/// assert_eq!(fast.len(), 7);
/// ```
#[derive(Debug, Clone)]
pub struct SpatialIndex {
    inputs: Vec<usize>,
    scale: Vec<f64>,
    n_indexed: usize,
    tree: Arc<Tree>,
}

/// Two indices are equal when they index the same rows under the same columns and scales
/// (the tree is a deterministic function of those and the memory).
impl PartialEq for SpatialIndex {
    fn eq(&self, other: &Self) -> bool {
        self.inputs == other.inputs
            && self.scale == other.scale
            && self.n_indexed == other.n_indexed
    }
}

impl SpatialIndex {
    /// Indexes all rows of `memory` under `inputs` and `scale`. `None` if the memory is
    /// empty, the dimension exceeds [`MAX_TREE_DIM`], there are more rows than the tree's
    /// item type holds, or the tree cannot be built; the caller then scans by brute force.
    pub fn build(memory: &Memory, inputs: &[usize], scale: &[f64]) -> Option<SpatialIndex> {
        Self::build_prefix(memory, inputs, scale, memory.len())
    }

    /// Like [`SpatialIndex::build`], over the first `n` rows only (the later ones are
    /// scanned by brute force): how a loaded model restores the index it was saved with.
    pub(crate) fn build_prefix(
        memory: &Memory,
        inputs: &[usize],
        scale: &[f64],
        n: usize,
    ) -> Option<SpatialIndex> {
        let dim = inputs.len();
        let n = n.min(memory.len());
        if n == 0 || dim == 0 || dim > MAX_TREE_DIM || n >= u32::MAX as usize {
            return None;
        }
        let mut pts = Vec::with_capacity(n * dim);
        for i in 0..n {
            let row = memory.row(i);
            pts.extend(inputs.iter().zip(scale).map(|(&c, &s)| row[c] * s));
        }
        let tree = Tree::build(&pts, dim)?;
        Some(SpatialIndex {
            inputs: inputs.to_vec(),
            scale: scale.to_vec(),
            n_indexed: n,
            tree: Arc::new(tree),
        })
    }

    /// Whether this index serves queries on `inputs` with `scale`.
    pub fn serves(&self, inputs: &[usize], scale: &[f64]) -> bool {
        self.inputs == inputs && self.scale == scale
    }

    /// Rows covered by the tree; later rows are scanned.
    pub fn n_indexed(&self) -> usize {
        self.n_indexed
    }

    /// Replaces `out` by every row with `q₀ < radius0` (query in the index's input
    /// columns, unscaled), in storage order: exactly what [`Memory::scan`] over all rows
    /// returns.
    pub fn neighbours(
        &self,
        memory: &Memory,
        query: &[f64],
        radius0: f64,
        out: &mut Vec<Neighbour>,
    ) {
        out.clear();
        if !radius0.is_finite() {
            memory.scan(0..memory.len(), &self.inputs, &self.scale, query, radius0, out);
            return;
        }
        let mut uq = [0.0; MAX_TREE_DIM];
        let mut umax: f64 = 0.0;
        for (j, (&q, &s)) in query.iter().zip(&self.scale).enumerate() {
            uq[j] = q * s;
            umax = umax.max(uq[j].abs());
        }
        let dim = self.inputs.len() as f64;
        // Rounding of x·s − q·s versus (x − q)·s is below 4ε(|u_q| + √r) per coordinate;
        // the slack is ~10⁵ times that.
        let slack = 1e-10 * dim * (radius0 + radius0.sqrt() * (umax + radius0.sqrt())) + 1e-300;
        let (inputs, scale) = (&self.inputs, &self.scale);
        self.tree.visit(&uq[..self.inputs.len()], radius0 + slack, &mut |i| {
            let q0 = memory.base_distance(i, inputs, scale, query);
            if q0 < radius0 {
                out.push(Neighbour { index: i, q0 });
            }
        });
        out.sort_unstable_by_key(|n| n.index);
        memory.scan(self.n_indexed..memory.len(), inputs, scale, query, radius0, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_pcg::Pcg64;

    fn random_memory(n: usize, dim: usize, rng: &mut Pcg64) -> Memory {
        let mut m = Memory::new(dim, 1);
        for _ in 0..n {
            let x: Vec<f64> = (0..dim).map(|_| rng.random_range(-1.0..1.0)).collect();
            m.add(&x, &[0.0]).unwrap();
        }
        m
    }

    #[test]
    fn tree_equals_brute_force_in_every_supported_dimension() {
        let mut rng = Pcg64::seed_from_u64(7);
        for dim in [1, 2, 3, 4, 5, 6, 7, 8, 11, 21] {
            let mut m = random_memory(700, dim, &mut rng);
            let inputs: Vec<usize> = (0..dim).collect();
            let scale: Vec<f64> = (0..dim).map(|_| rng.random_range(0.5..3.0)).collect();
            let idx = SpatialIndex::build(&m, &inputs, &scale).unwrap();
            // A tail of rows added after the build is scanned.
            for _ in 0..37 {
                let x: Vec<f64> = (0..dim).map(|_| rng.random_range(-1.0..1.0)).collect();
                m.add(&x, &[0.0]).unwrap();
            }
            let (mut fast, mut slow) = (Vec::new(), Vec::new());
            for t in 0..60 {
                let q: Vec<f64> = (0..dim).map(|_| rng.random_range(-1.2..1.2)).collect();
                let r = [0.05, 0.3, 1.0, 4.0, 20.0][t % 5] * dim as f64;
                idx.neighbours(&m, &q, r, &mut fast);
                slow.clear();
                m.scan(0..m.len(), &inputs, &scale, &q, r, &mut slow);
                assert_eq!(fast, slow, "dim {dim}, query {t}");
            }
        }
    }

    #[test]
    fn tree_handles_duplicates_and_constant_columns() {
        let mut m = Memory::new(3, 1);
        for i in 0..500 {
            let v = (i % 7) as f64;
            m.add(&[v, 1.0, (i % 3) as f64], &[0.0]).unwrap();
        }
        let idx = SpatialIndex::build(&m, &[0, 1, 2], &[1.0, 1.0, 1.0]).unwrap();
        let (mut fast, mut slow) = (Vec::new(), Vec::new());
        let mut found = 0;
        for q in [[3.0, 1.0, 1.0], [0.0, 1.0, 0.0], [6.5, 0.0, 2.0]] {
            idx.neighbours(&m, &q, 1.01, &mut fast);
            m.scan(0..m.len(), &[0, 1, 2], &[1.0; 3], &q, 1.01, &mut slow);
            assert_eq!(fast, slow);
            found += fast.len();
            slow.clear();
        }
        assert!(found > 100);
    }

    #[test]
    fn boundary_points_agree() {
        // Points exactly on the radius are excluded by both (strict `<`).
        let mut m = Memory::new(1, 1);
        for i in 0..200 {
            m.add(&[i as f64 * 0.1], &[0.0]).unwrap();
        }
        let idx = SpatialIndex::build(&m, &[0], &[1.0]).unwrap();
        let (mut fast, mut slow) = (Vec::new(), Vec::new());
        let q = [10.0];
        let r0 = m.base_distance(120, &[0], &[1.0], &q);
        idx.neighbours(&m, &q, r0, &mut fast);
        m.scan(0..m.len(), &[0], &[1.0], &q, r0, &mut slow);
        assert_eq!(fast, slow);
        assert!(!fast.iter().any(|n| n.index == 120));
    }
}
