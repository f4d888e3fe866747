//! Neighbour search on a uniform grid with cell size `H`, compact (CSR) neighbour lists per phase pair.
//!
//! A [`Grid`] sorts the points of one phase by cell (a parallel sort of `(cell key, index)` pairs, so the order is
//! deterministic). The grid needs no fixed domain: cell coordinates are taken relative to the bounding box of the
//! points at each rebuild, so particles far outside the initial box are found like any other. A query walks, for
//! every point of another (or the same) phase, the `3^(D−1)` rows of neighbouring cells; cells along the first axis
//! are consecutive keys, so each row is one binary search and a linear scan. Where the points' box has few cells
//! per point (nearly always), a dense table of cell starts (a counting sort) replaces the keys: each row is then
//! one contiguous slice of the sorted points, found without a search.
//!
//! [`VerletLists`] keeps the candidates within `(1 + SKIN) H` between steps and searches again only after the
//! points have moved `SKIN · H` (each step filters the candidates to the exact lists): the solver's lists of moving
//! particles go through it.
//!
//! [`NeighborList`] stores, for each query point, the neighbours within the support radius in one index array with
//! offsets (CSR), and caches `W` and `∇W` per pair: positions stay fixed from the neighbour search to the end of a
//! step (MODEL.md Sec. 3.5), so every solver iteration reuses them instead of re-evaluating the kernel.

use crate::kernel::CubicSpline;
use crate::math::{Real, Vector, MIN_PARALLEL_LEN};
use rayon::prelude::*;

/// Number of query points handled by one parallel task when building lists.
const QUERY_CHUNK: usize = 512;

/// Bits per axis in a cell key: 32 in 2D, 21 in 3D (63 bits in all).
const fn bits_per_axis(d: usize) -> u32 {
    if d <= 2 {
        32
    } else {
        21
    }
}

/// Points of one phase sorted by grid cell.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Grid<const D: usize> {
    cell_size: Real,
    /// True if some axis has more cells than a key can hold, so that points beyond the last cell were stored in
    /// it (and queries beyond it must look there).
    clamped: bool,
    #[serde(with = "crate::serde_arrays::one")]
    origin: [Real; D],
    /// Largest cell coordinate per axis (cells are `0..=max_cell[d]`).
    #[serde(with = "crate::serde_arrays::one")]
    max_cell: [i64; D],
    /// Sorted unique keys of the non-empty cells.
    keys: Vec<u64>,
    /// `starts[c]..starts[c + 1]` is the range of `order` in cell `keys[c]`.
    starts: Vec<u32>,
    /// Point indices sorted by cell, then by index.
    order: Vec<u32>,
    /// The points' positions in the order of `order`, so that a query streams its candidates' positions.
    sorted: Vec<Vector<D>>,
    /// Where the grid's box has few cells for its points (the usual case): `dense[c]..dense[c + 1]` is the range of
    /// `order` in the cell of linear index `c = c_0 + n_0 (c_1 + n_1 c_2)` (empty: use `keys` and `starts`).
    dense: Vec<u32>,
}

/// A grid uses the dense cell table when its box has at most this many cells per point (plus a fixed allowance).
const DENSE_CELLS_PER_POINT: usize = 8;

impl<const D: usize> Default for Grid<D> {
    fn default() -> Self {
        Self {
            cell_size: 1.0,
            clamped: false,
            origin: [0.0; D],
            max_cell: [0; D],
            keys: Vec::new(),
            starts: Vec::new(),
            order: Vec::new(),
            sorted: Vec::new(),
            dense: Vec::new(),
        }
    }
}

impl<const D: usize> Grid<D> {
    /// Builds the grid of `points` with cells of edge `cell_size` (the kernel support `H`).
    pub fn build(points: &[Vector<D>], cell_size: Real) -> Self {
        assert!(cell_size > 0.0);
        let mut clamped = false;
        let mut origin = [0.0; D];
        let mut max_cell = [0i64; D];
        if !points.is_empty() {
            let (lo, hi) = points
                .par_iter()
                .fold(
                    || ([Real::INFINITY; D], [Real::NEG_INFINITY; D]),
                    |(mut lo, mut hi), p| {
                        for d in 0..D {
                            lo[d] = lo[d].min(p[d]);
                            hi[d] = hi[d].max(p[d]);
                        }
                        (lo, hi)
                    },
                )
                .reduce(
                    || ([Real::INFINITY; D], [Real::NEG_INFINITY; D]),
                    |(mut a, mut b), (c, e)| {
                        for d in 0..D {
                            a[d] = a[d].min(c[d]);
                            b[d] = b[d].max(e[d]);
                        }
                        (a, b)
                    },
                );
            let limit = (1i64 << bits_per_axis(D)) - 1;
            for d in 0..D {
                origin[d] = if lo[d].is_finite() { lo[d] } else { 0.0 };
                let extent = if hi[d].is_finite() {
                    ((hi[d] - origin[d]) / cell_size).floor()
                } else {
                    0.0
                };
                clamped |= extent > limit as Real;
                max_cell[d] = (extent as i64).clamp(0, limit);
            }
        }
        let mut grid = Self {
            cell_size,
            clamped,
            origin,
            max_cell,
            ..Default::default()
        };
        let cells = max_cell
            .iter()
            .try_fold(1usize, |c, &m| c.checked_mul(m as usize + 1))
            .unwrap_or(usize::MAX);
        if !points.is_empty() && cells <= DENSE_CELLS_PER_POINT * points.len() + 4096 {
            // Counting sort by linear cell index: the same order as sorting by key (axis 0 fastest), in O(n).
            let linear: Vec<u32> = points
                .par_iter()
                .with_min_len(MIN_PARALLEL_LEN)
                .map(|p| grid.linear(&grid.clamped_cell(p)) as u32)
                .collect();
            let mut dense = vec![0u32; cells + 1];
            for &c in &linear {
                dense[c as usize + 1] += 1;
            }
            for c in 0..cells {
                dense[c + 1] += dense[c];
            }
            let mut cursor = dense.clone();
            let mut order = vec![0u32; points.len()];
            for (i, &c) in linear.iter().enumerate() {
                let at = &mut cursor[c as usize];
                order[*at as usize] = i as u32;
                *at += 1;
            }
            grid.sorted = order.iter().map(|&i| points[i as usize]).collect();
            grid.order = order;
            grid.dense = dense;
            return grid;
        }
        let mut pairs: Vec<(u64, u32)> = points
            .par_iter()
            .enumerate()
            .map(|(i, p)| (grid.key(&grid.clamped_cell(p)), i as u32))
            .collect();
        pairs.par_sort_unstable();
        grid.order = pairs.iter().map(|&(_, i)| i).collect();
        grid.sorted = grid.order.iter().map(|&i| points[i as usize]).collect();
        for (pos, &(k, _)) in pairs.iter().enumerate() {
            if grid.keys.last() != Some(&k) {
                grid.keys.push(k);
                grid.starts.push(pos as u32);
            }
        }
        grid.starts.push(pairs.len() as u32);
        grid
    }

    /// Point indices sorted by cell: a permutation that improves memory locality when particles are re-sorted.
    pub fn sorted_order(&self) -> &[u32] {
        &self.order
    }

    /// Number of non-empty cells.
    pub fn occupied_cells(&self) -> usize {
        if self.dense.is_empty() {
            self.keys.len()
        } else {
            self.dense.windows(2).filter(|w| w[1] > w[0]).count()
        }
    }

    /// The linear index `c_0 + n_0 (c_1 + n_1 c_2)` of cell `c` (inside the grid) in the dense table.
    #[inline]
    fn linear(&self, c: &[i64; D]) -> usize {
        let mut index = 0usize;
        for d in (0..D).rev() {
            index = index * (self.max_cell[d] as usize + 1) + c[d] as usize;
        }
        index
    }

    /// Cell coordinates of `p` relative to the grid origin (may be negative or beyond the grid for query points).
    #[inline]
    fn cell(&self, p: &Vector<D>) -> [i64; D] {
        let mut c = [0i64; D];
        for d in 0..D {
            let f = ((p[d] - self.origin[d]) / self.cell_size).floor();
            // NaN maps to 0 (the caller reports non-finite state); huge values saturate.
            c[d] = if f.is_nan() { 0 } else { f as i64 };
        }
        c
    }

    #[inline]
    fn clamped_cell(&self, p: &Vector<D>) -> [i64; D] {
        let mut c = self.cell(p);
        for (c, max) in c.iter_mut().zip(&self.max_cell) {
            *c = (*c).clamp(0, *max);
        }
        c
    }

    #[inline]
    fn key(&self, c: &[i64; D]) -> u64 {
        let bits = bits_per_axis(D);
        let mut k = 0u64;
        for d in (0..D).rev() {
            k = (k << bits) | c[d] as u64;
        }
        k
    }

    /// Calls `f(j, x_j)` for every point `j` (at `x_j`) of this grid in the cells around `p` (a superset of the
    /// neighbours).
    #[inline]
    pub fn for_each_candidate(&self, p: &Vector<D>, mut f: impl FnMut(u32, &Vector<D>)) {
        if self.order.is_empty() {
            return;
        }
        // Clamp to the grid: points beyond the last cell were stored in it (see `clamped_cell`), so a query beyond
        // it looks there too; otherwise a query more than a cell outside has no candidates.
        let c = if self.clamped {
            self.clamped_cell(p)
        } else {
            self.cell(p)
        };
        let mut lo = [0i64; D];
        let mut hi = [0i64; D];
        for d in 0..D {
            lo[d] = (c[d] - 1).max(0);
            hi[d] = (c[d] + 1).min(self.max_cell[d]);
            if lo[d] > hi[d] {
                // The query cell is more than one cell outside the grid: nothing can be within H.
                if c[d] - 1 > self.max_cell[d] || c[d] + 1 < 0 {
                    return;
                }
            }
        }
        // Iterate over the rows (all axes but the first), each a contiguous key range along axis 0.
        let mut row = lo;
        loop {
            let mut first = row;
            first[0] = lo[0];
            let mut last = row;
            last[0] = hi[0];
            if !self.dense.is_empty() {
                // The row's cells are consecutive in the table, so their points are one slice of `order`.
                let (c0, c1) = (self.linear(&first), self.linear(&last));
                let range = self.dense[c0] as usize..self.dense[c1 + 1] as usize;
                for (&j, x) in self.order[range.clone()].iter().zip(&self.sorted[range]) {
                    f(j, x);
                }
            } else {
                let (k0, k1) = (self.key(&first), self.key(&last));
                let mut c = self.keys.partition_point(|&k| k < k0);
                while c < self.keys.len() && self.keys[c] <= k1 {
                    let range = self.starts[c] as usize..self.starts[c + 1] as usize;
                    for (&j, x) in self.order[range.clone()].iter().zip(&self.sorted[range]) {
                        f(j, x);
                    }
                    c += 1;
                }
            }
            // Advance the row counter over axes 1..D.
            let mut d = 1;
            loop {
                if d == D {
                    return;
                }
                row[d] += 1;
                if row[d] <= hi[d] {
                    break;
                }
                row[d] = lo[d];
                d += 1;
            }
        }
    }
}

/// Neighbour lists kept across steps with a skin (Verlet lists): the candidates within `(1 + skin) H` are searched
/// only when the points have moved too far since the last search, and every step filters them to the exact lists
/// within `H`, caching the kernel in the same pass. Exact: a pair within `H` now was within
/// `H + d_q + d_d ≤ (1 + skin) H` at the search, `d_q` and `d_d` the largest displacements of query and data
/// points since then, and a search runs whenever `d_q + d_d > skin H`. Displacements are measured per index, so
/// anything that changes which particle an index holds (a re-sort, a source) either keeps the bound or exceeds it;
/// a change of either count forces a search. Deterministic: the lists keep the candidates' order.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct VerletLists<const D: usize> {
    candidates: NeighborList<D>,
    queries: Vec<Vector<D>>,
    data: Vec<Vector<D>>,
    searches: u64,
}

/// The skin of [`VerletLists`], relative to the support radius: candidates are `(1 + SKIN)³ ≈ 1.33` times the
/// neighbours in 3D, and a search runs after the points have moved `SKIN · H` in all.
pub const SKIN: Real = 0.1;

impl<const D: usize> VerletLists<D> {
    /// The exact lists of `queries` among `data` within `radius`, with kernel caches, written into `out` (reusing
    /// its buffers: once they are large enough, a step between two searches allocates nothing); `same_set` as in
    /// [`NeighborList::build`]. Searches again (building its own grid of `data`) only when needed.
    pub fn update_into(
        &mut self,
        queries: &[Vector<D>],
        data: &[Vector<D>],
        radius: Real,
        same_set: bool,
        kernel: &CubicSpline<D>,
        out: &mut NeighborList<D>,
    ) {
        let largest = |now: &[Vector<D>], then: &[Vector<D>]| {
            now.par_iter()
                .zip(then.par_iter())
                .map(|(a, b)| (a - b).norm_squared())
                .reduce(|| 0.0, Real::max)
                .sqrt()
        };
        let stale = self.searches == 0
            || queries.len() != self.queries.len()
            || (!same_set && data.len() != self.data.len())
            || {
                let moved = largest(queries, &self.queries)
                    + if same_set {
                        0.0
                    } else {
                        largest(data, &self.data)
                    };
                // With one set, both ends of a pair are query points.
                let moved = if same_set { 2.0 * moved } else { moved };
                moved > SKIN * radius || moved.is_nan()
            };
        if stale {
            let reach = radius * (1.0 + SKIN);
            let grid = Grid::build(data, reach);
            self.candidates = NeighborList::build(queries, data, &grid, reach, same_set);
            self.queries.clear();
            self.queries.extend_from_slice(queries);
            // One set: the query positions are the data positions.
            self.data.clear();
            if !same_set {
                self.data.extend_from_slice(data);
            }
            self.searches += 1;
        }
        self.candidates
            .filter_into(queries, data, radius, kernel, out);
    }

    /// Number of spatial searches so far.
    pub fn searches(&self) -> u64 {
        self.searches
    }
}

/// Neighbours of each point of a query phase within a phase of data points, in CSR form, with cached kernel values.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct NeighborList<const D: usize> {
    offsets: Vec<u32>,
    indices: Vec<u32>,
    /// `W(x_i − x_j)` per stored pair, in single precision (see [`PairReal`]).
    w: Vec<PairReal>,
    /// `∇_i W(x_i − x_j)` per stored pair, in single precision.
    #[serde(with = "crate::serde_arrays::many")]
    grad_w: Vec<[PairReal; D]>,
}

/// Storage type of the per-pair kernel caches. The solver iterations stream these arrays once or twice per
/// iteration and are bound by memory bandwidth, so halving the bytes per pair (4 + 4·D instead of 8 + 8·D) pays
/// directly (`benches/step.rs`). Every sum is still accumulated in `Real` (f64): a cached value's relative rounding
/// error is 6e-8, far below every solver tolerance used (≥ 1e-6 on the relative density error).
pub type PairReal = f32;

impl<const D: usize> NeighborList<D> {
    /// Finds, for every `queries[i]`, the points `data[j]` of `grid` with `|queries[i] − data[j]| < radius`.
    /// With `same_set`, `queries` and `data` are the same phase and `j = i` is left out (the self term is added
    /// explicitly where a sum includes it).
    pub fn build(
        queries: &[Vector<D>],
        data: &[Vector<D>],
        grid: &Grid<D>,
        radius: Real,
        same_set: bool,
    ) -> Self {
        debug_assert_eq!(
            data.len(),
            grid.order.len(),
            "the grid holds the data points"
        );
        let r2 = radius * radius;
        let chunks: Vec<(Vec<u32>, Vec<u32>)> = queries
            .par_chunks(QUERY_CHUNK)
            .enumerate()
            .map(|(c, chunk)| {
                let mut counts = Vec::with_capacity(chunk.len());
                let mut idx = Vec::with_capacity(chunk.len() * 24);
                for (k, p) in chunk.iter().enumerate() {
                    let i = (c * QUERY_CHUNK + k) as u32;
                    let before = idx.len();
                    grid.for_each_candidate(p, |j, x| {
                        if (same_set && j == i) || (p - x).norm_squared() >= r2 {
                            return;
                        }
                        idx.push(j);
                    });
                    counts.push((idx.len() - before) as u32);
                }
                (counts, idx)
            })
            .collect();
        let total: usize = chunks.iter().map(|(_, idx)| idx.len()).sum();
        let mut offsets = Vec::with_capacity(queries.len() + 1);
        let mut indices = Vec::with_capacity(total);
        offsets.push(0u32);
        for (counts, idx) in chunks {
            for n in counts {
                offsets.push(offsets.last().unwrap() + n);
            }
            indices.extend_from_slice(&idx);
        }
        Self {
            offsets,
            indices,
            w: Vec::new(),
            grad_w: Vec::new(),
        }
    }

    /// The pairs of this list closer than `radius` at positions `queries`, `data`, in this list's order, with
    /// `W` and `∇W` cached (what [`build`](Self::build) and [`cache_kernel`](Self::cache_kernel) would give, up to
    /// the order of each point's neighbours), written into `out` and reusing its buffers. Two parallel passes: the
    /// first counts each point's pairs (distances only), the second writes the pairs and their kernel values
    /// straight into their final slots, so nothing is copied and, once `out` is large enough, nothing allocated.
    pub fn filter_into(
        &self,
        queries: &[Vector<D>],
        data: &[Vector<D>],
        radius: Real,
        kernel: &CubicSpline<D>,
        out: &mut Self,
    ) {
        let r2 = radius * radius;
        let n = queries.len();
        out.offsets.resize(n + 1, 0);
        out.offsets[0] = 0;
        out.offsets[1..]
            .par_chunks_mut(QUERY_CHUNK)
            .enumerate()
            .for_each(|(c, counts)| {
                for (k, count) in counts.iter_mut().enumerate() {
                    let i = c * QUERY_CHUNK + k;
                    let p = &queries[i];
                    *count = self
                        .of(i)
                        .iter()
                        .filter(|&&j| (p - data[j as usize]).norm_squared() < r2)
                        .count() as u32;
                }
            });
        for i in 0..n {
            out.offsets[i + 1] += out.offsets[i];
        }
        let total = out.offsets[n] as usize;
        out.indices.resize(total, 0);
        out.w.resize(total, 0.0);
        out.grad_w.resize(total, [0.0; D]);
        let offsets = &out.offsets;
        let mut idx_rest: &mut [u32] = &mut out.indices;
        let mut w_rest: &mut [PairReal] = &mut out.w;
        let mut g_rest: &mut [[PairReal; D]] = &mut out.grad_w;
        let mut tasks = Vec::with_capacity(n.div_ceil(QUERY_CHUNK));
        for i0 in (0..n).step_by(QUERY_CHUNK) {
            let i1 = (i0 + QUERY_CHUNK).min(n);
            let len = (offsets[i1] - offsets[i0]) as usize;
            let (idx_head, idx_tail) = std::mem::take(&mut idx_rest).split_at_mut(len);
            let (w_head, w_tail) = std::mem::take(&mut w_rest).split_at_mut(len);
            let (g_head, g_tail) = std::mem::take(&mut g_rest).split_at_mut(len);
            idx_rest = idx_tail;
            w_rest = w_tail;
            g_rest = g_tail;
            tasks.push((i0, i1, idx_head, w_head, g_head));
        }
        tasks.into_par_iter().for_each(|(i0, i1, idx, w, g)| {
            let mut slot = 0;
            for (i, p) in (i0..i1).zip(&queries[i0..i1]) {
                for &j in self.of(i) {
                    let x = p - data[j as usize];
                    if x.norm_squared() < r2 {
                        let (wx, gw) = kernel.w_and_grad(&x);
                        idx[slot] = j;
                        w[slot] = wx as PairReal;
                        g[slot] = std::array::from_fn(|d| gw[d] as PairReal);
                        slot += 1;
                    }
                }
            }
            debug_assert_eq!(slot, idx.len(), "the count pass and the fill pass agree");
        });
    }

    /// Evaluates and caches `W` and `∇W` for every stored pair.
    pub fn cache_kernel(
        &mut self,
        queries: &[Vector<D>],
        data: &[Vector<D>],
        kernel: &CubicSpline<D>,
    ) {
        let n = self.indices.len();
        self.w.resize(n, 0.0);
        self.grad_w.resize(n, [0.0; D]);
        let offsets = &self.offsets;
        let indices = &self.indices;
        // Split the pair arrays at particle boundaries so each task writes its own contiguous slice.
        let mut w_rest: &mut [PairReal] = &mut self.w;
        let mut g_rest: &mut [[PairReal; D]] = &mut self.grad_w;
        let mut tasks = Vec::new();
        for (c, chunk) in queries.chunks(QUERY_CHUNK).enumerate() {
            let i0 = c * QUERY_CHUNK;
            let i1 = i0 + chunk.len();
            let len = (offsets[i1] - offsets[i0]) as usize;
            let (w_head, w_tail) = std::mem::take(&mut w_rest).split_at_mut(len);
            let (g_head, g_tail) = std::mem::take(&mut g_rest).split_at_mut(len);
            w_rest = w_tail;
            g_rest = g_tail;
            tasks.push((i0, i1, w_head, g_head));
        }
        tasks.into_par_iter().for_each(|(i0, i1, w, g)| {
            let base = offsets[i0] as usize;
            for i in i0..i1 {
                for p in offsets[i] as usize..offsets[i + 1] as usize {
                    let x = queries[i] - data[indices[p] as usize];
                    let (wx, gw) = kernel.w_and_grad(&x);
                    w[p - base] = wx as PairReal;
                    g[p - base] = std::array::from_fn(|d| gw[d] as PairReal);
                }
            }
        });
    }

    /// The reverse lists: for every data point `j` of this list, the query points that have it as a neighbour,
    /// with the cached kernel values carried over (`W` is symmetric, `∇W` changes sign). Equal to a spatial query
    /// of the data points among the query points, at the cost of a counting sort of the pairs.
    pub fn transpose(&self, data_len: usize) -> Self {
        let mut out = Self::default();
        self.transpose_into(data_len, &mut out, None);
        out
    }

    /// [`transpose`](Self::transpose), also returning for every pair slot of the transpose the slot of the same
    /// pair in `self` (to read per-pair data stored in this list's order from the transposed side).
    pub fn transpose_with_origin(&self, data_len: usize) -> (Self, Vec<u32>) {
        let mut out = Self::default();
        let mut origin = Vec::new();
        self.transpose_into(data_len, &mut out, Some(&mut origin));
        (out, origin)
    }

    /// [`transpose`](Self::transpose) into `out` (and the origin slots of
    /// [`transpose_with_origin`](Self::transpose_with_origin) into `origin` if given), reusing their buffers.
    pub fn transpose_into(
        &self,
        data_len: usize,
        out: &mut Self,
        mut origin: Option<&mut Vec<u32>>,
    ) {
        let n = self.indices.len();
        let cached = self.w.len() == n;
        out.offsets.clear();
        out.offsets.resize(data_len + 1, 0);
        for &j in &self.indices {
            out.offsets[j as usize + 1] += 1;
        }
        for k in 0..data_len {
            out.offsets[k + 1] += out.offsets[k];
        }
        out.indices.resize(n, 0);
        out.w.resize(if cached { n } else { 0 }, 0.0);
        out.grad_w.resize(if cached { n } else { 0 }, [0.0; D]);
        if let Some(o) = origin.as_deref_mut() {
            o.resize(n, 0);
        }
        // Each data point's next free slot; the offsets are restored below.
        for i in 0..self.len() {
            for p in self.range(i) {
                let j = self.indices[p] as usize;
                let slot = out.offsets[j] as usize;
                out.offsets[j] += 1;
                out.indices[slot] = i as u32;
                if let Some(o) = origin.as_deref_mut() {
                    o[slot] = p as u32;
                }
                if cached {
                    out.w[slot] = self.w[p];
                    out.grad_w[slot] = self.grad_w[p].map(|g| -g);
                }
            }
        }
        // After the fill, offsets[j] is the end of j's slots, which is the start of j + 1's.
        for k in (1..=data_len).rev() {
            out.offsets[k] = out.offsets[k - 1];
        }
        out.offsets[0] = 0;
    }

    /// Lists for `queries` query points without any neighbour (a phase pair that a scene does not have).
    pub fn empty(queries: usize) -> Self {
        Self {
            offsets: vec![0; queries + 1],
            ..Default::default()
        }
    }

    /// Number of query points.
    pub fn len(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }

    /// True if there are no query points.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Total number of stored pairs.
    pub fn pair_count(&self) -> usize {
        self.indices.len()
    }

    /// Range of pair slots of query point `i`.
    #[inline]
    pub fn range(&self, i: usize) -> std::ops::Range<usize> {
        self.offsets[i] as usize..self.offsets[i + 1] as usize
    }

    /// Neighbour indices of query point `i`.
    #[inline]
    pub fn of(&self, i: usize) -> &[u32] {
        &self.indices[self.range(i)]
    }

    /// Neighbour index stored in pair slot `p`.
    #[inline]
    pub fn index(&self, p: usize) -> usize {
        self.indices[p] as usize
    }

    /// Cached `W` of pair slot `p` (after [`cache_kernel`](Self::cache_kernel)).
    #[inline]
    pub fn w(&self, p: usize) -> Real {
        Real::from(self.w[p])
    }

    /// Cached `∇_i W` of pair slot `p` (after [`cache_kernel`](Self::cache_kernel)).
    #[inline]
    pub fn grad_w(&self, p: usize) -> Vector<D> {
        let g = &self.grad_w[p];
        Vector::<D>::from_fn(|d, _| Real::from(g[d]))
    }

    /// `(j, W_ij)` for every neighbour `j` of query point `i`, in slot order (after
    /// [`cache_kernel`](Self::cache_kernel)); like [`gradients`](Self::gradients), without bounds checks per slot.
    #[inline]
    pub fn kernels(&self, i: usize) -> impl Iterator<Item = (usize, Real)> + '_ {
        let slots = self.range(i);
        self.indices[slots.clone()]
            .iter()
            .zip(&self.w[slots])
            .map(|(&j, &w)| (j as usize, Real::from(w)))
    }

    /// `(j, ∇_i W_ij)` for every neighbour `j` of query point `i`, in slot order (after
    /// [`cache_kernel`](Self::cache_kernel)). Walks the two slices of `i`'s slots together, so the solver's
    /// innermost loops carry no bounds checks on them (the same values as [`index`](Self::index) and
    /// [`grad_w`](Self::grad_w) slot by slot).
    #[inline]
    pub fn gradients(&self, i: usize) -> impl Iterator<Item = (usize, Vector<D>)> + '_ {
        let slots = self.range(i);
        self.indices[slots.clone()]
            .iter()
            .zip(&self.grad_w[slots])
            .map(|(&j, g)| (j as usize, Vector::<D>::from_fn(|d, _| Real::from(g[d]))))
    }

    /// The factor `c = ∇W·x/‖x‖²` of the cached `∇_i W` of pair slot `p` projected on `x = x_i − x_j`: `c x` is
    /// exactly parallel to `x` (0 for coincident points, where `∇W = 0`). The kernel's gradient is radial, but its
    /// f32 rounding is parallel to `x` only to 6e-8; operators of the form `∇W (v·x)` (viscosity, Eq. 18; drag,
    /// Eq. 16) are symmetric only with an exactly radial gradient, which the conjugate-gradient solve relies on, and
    /// they store this one scalar per pair instead of the vector. `c` is the same in every bit for the pair's two
    /// orders (`∇W_ji = −∇W_ij` and `x_ji = −x_ij` exactly).
    #[inline]
    pub fn radial_grad_factor(&self, p: usize, x: &Vector<D>) -> Real {
        let r2 = x.norm_squared();
        if r2 > 0.0 {
            self.grad_w(p).dot(x) / r2
        } else {
            0.0
        }
    }

    /// Bytes held by the lists and caches (for memory estimates).
    pub fn heap_bytes(&self) -> usize {
        self.offsets.capacity() * 4
            + self.indices.capacity() * 4
            + self.w.capacity() * std::mem::size_of::<PairReal>()
            + self.grad_w.capacity() * std::mem::size_of::<[PairReal; D]>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute_force<const D: usize>(
        q: &[Vector<D>],
        data: &[Vector<D>],
        r: Real,
        same: bool,
    ) -> Vec<Vec<u32>> {
        q.iter()
            .enumerate()
            .map(|(i, p)| {
                let mut v: Vec<u32> = (0..data.len() as u32)
                    .filter(|&j| {
                        !(same && j as usize == i) && (p - data[j as usize]).norm_squared() < r * r
                    })
                    .collect();
                v.sort();
                v
            })
            .collect()
    }

    fn check<const D: usize>(q: &[Vector<D>], data: &[Vector<D>], r: Real, same: bool) {
        let grid = Grid::build(data, r);
        let list = NeighborList::build(q, data, &grid, r, same);
        let expected = brute_force(q, data, r, same);
        assert_eq!(list.len(), q.len());
        for (i, e) in expected.iter().enumerate() {
            let mut got = list.of(i).to_vec();
            got.sort();
            assert_eq!(&got, e, "neighbours of point {i} at {:?}", q[i]);
        }
    }

    fn random_points<const D: usize>(n: usize, scale: Real, seed: &mut u64) -> Vec<Vector<D>> {
        (0..n)
            .map(|_| {
                Vector::<D>::from_fn(|_, _| {
                    *seed = seed
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    ((*seed >> 11) as Real / (1u64 << 53) as Real - 0.3) * scale
                })
            })
            .collect()
    }

    fn lattice<const D: usize>(n: usize, s: Real) -> Vec<Vector<D>> {
        let total = n.pow(D as u32);
        (0..total)
            .map(|mut k| {
                Vector::<D>::from_fn(|_, _| {
                    let c = k % n;
                    k /= n;
                    c as Real * s
                })
            })
            .collect()
    }

    fn suite<const D: usize>() {
        let mut seed = 7;
        let r = 0.1;
        let pts = random_points::<D>(if D == 2 { 2000 } else { 3000 }, 1.0, &mut seed);
        check(&pts, &pts, r, true);
        // Lattice with spacing r/2: many points lie exactly on cell borders and at distance exactly r.
        let lat = lattice::<D>(if D == 2 { 30 } else { 12 }, r / 2.0);
        check(&lat, &lat, r, true);
        // Points far outside the box of the data, and a cross-phase query.
        let mut q = random_points::<D>(500, 1.0, &mut seed);
        q.extend(random_points::<D>(20, 1e4, &mut seed));
        q.push(Vector::<D>::repeat(-1e6));
        check(&q, &pts, r, false);
        let mut far = pts.clone();
        far.push(Vector::<D>::repeat(5e3));
        far.push(Vector::<D>::repeat(5e3 + 0.05));
        check(&far, &far, r, true);
        // Beyond the keys' range per axis: points clamped into the last cell, found by queries beyond it.
        let mut huge = pts.clone();
        huge.push(Vector::<D>::repeat(1e9));
        huge.push(Vector::<D>::repeat(1e9 + 0.05));
        check(&huge, &huge, r, true);
        // The compact box takes the dense cell table, the far-flung ones the sorted keys: all paths are checked.
        assert!(!Grid::build(&pts, r).dense.is_empty());
        let (sparse, clamped) = (Grid::build(&far, r), Grid::build(&huge, r));
        assert!(sparse.dense.is_empty() && !sparse.clamped);
        assert!(clamped.dense.is_empty() && clamped.clamped);
        // Empty sets.
        check::<D>(&[], &pts, r, false);
        check::<D>(&pts[..10], &[], r, false);
    }

    #[test]
    fn grid_matches_brute_force_2d() {
        suite::<2>();
    }

    #[test]
    fn grid_matches_brute_force_3d() {
        suite::<3>();
    }

    /// Point `i`'s neighbours with their cached kernel values, bit for bit, sorted.
    fn sorted_pairs(l: &NeighborList<3>, i: usize) -> Vec<(u32, u64, [u64; 3])> {
        let mut v: Vec<(u32, u64, [u64; 3])> = l
            .range(i)
            .map(|p| {
                (
                    l.index(p) as u32,
                    l.w(p).to_bits(),
                    l.grad_w(p).map(|c| c.to_bits()).into(),
                )
            })
            .collect();
        v.sort();
        v
    }

    #[test]
    fn verlet_lists_equal_a_fresh_search_as_the_points_move() {
        let mut seed = 5;
        let k = CubicSpline::<3>::new(0.12);
        let h = k.support();
        let mut a = random_points::<3>(1200, 1.0, &mut seed);
        let mut b = random_points::<3>(800, 1.0, &mut seed);
        let (mut same, mut cross) = (VerletLists::default(), VerletLists::default());
        // The lists are written into the same buffers every step (as the solver does); their transposes too.
        let (mut same_out, mut cross_out) = (NeighborList::default(), NeighborList::default());
        let mut transposed = NeighborList::default();
        // Steps of 0.2 % of H keep the candidates for a while; a jump of H forces a search.
        for step in 0..12 {
            let amplitude = if step == 8 { h } else { 0.002 * h };
            for p in a.iter_mut().chain(b.iter_mut()) {
                *p += random_points::<3>(1, amplitude, &mut seed)[0];
            }
            for (cache, out, data, same_set) in [
                (&mut same, &mut same_out, &a, true),
                (&mut cross, &mut cross_out, &b, false),
            ] {
                cache.update_into(&a, data, h, same_set, &k, out);
                let got = &*out;
                let mut want = NeighborList::build(&a, data, &Grid::build(data, h), h, same_set);
                want.cache_kernel(&a, data, &k);
                for i in 0..a.len() {
                    assert_eq!(
                        sorted_pairs(got, i),
                        sorted_pairs(&want, i),
                        "step {step}, point {i}"
                    );
                }
                got.transpose_into(data.len(), &mut transposed, None);
                let fresh = want.transpose(data.len());
                for j in 0..data.len() {
                    assert_eq!(
                        sorted_pairs(&transposed, j),
                        sorted_pairs(&fresh, j),
                        "step {step}, transposed point {j}"
                    );
                }
            }
        }
        assert!(
            same.searches() >= 2 && same.searches() < 12,
            "{}",
            same.searches()
        );
        assert!(
            cross.searches() >= 2 && cross.searches() < 12,
            "{}",
            cross.searches()
        );
    }

    #[test]
    fn transpose_equals_the_reverse_spatial_query() {
        let mut seed = 11;
        let a = random_points::<3>(1500, 1.0, &mut seed);
        let b = random_points::<3>(900, 1.0, &mut seed);
        let k = CubicSpline::<3>::new(0.12);
        let mut ab = NeighborList::build(&a, &b, &Grid::build(&b, k.support()), k.support(), false);
        ab.cache_kernel(&a, &b, &k);
        let mut ba = NeighborList::build(&b, &a, &Grid::build(&a, k.support()), k.support(), false);
        ba.cache_kernel(&b, &a, &k);
        let t = ab.transpose(b.len());
        assert_eq!(t.len(), b.len());
        for j in 0..b.len() {
            let (got, want) = (sorted_pairs(&t, j), sorted_pairs(&ba, j));
            assert_eq!(got, want, "reverse neighbours of point {j}");
        }
    }

    #[test]
    fn kernel_cache_matches_direct_evaluation() {
        let mut seed = 3;
        let pts = random_points::<3>(2000, 1.0, &mut seed);
        let k = CubicSpline::<3>::new(0.12);
        let grid = Grid::build(&pts, k.support());
        let mut list = NeighborList::build(&pts, &pts, &grid, k.support(), true);
        list.cache_kernel(&pts, &pts, &k);
        for i in 0..pts.len() {
            for p in list.range(i) {
                let x = pts[i] - pts[list.index(p)];
                // Stored in f32, rounded to nearest: relative error at most 2⁻²⁴ of each value.
                let round = |exact: Real| exact.abs() * Real::powi(2.0, -24);
                assert!((list.w(p) - k.w(&x)).abs() <= round(k.w(&x)));
                let (g, exact) = (list.grad_w(p), k.grad_w(&x));
                for d in 0..3 {
                    assert!(
                        (g[d] - exact[d]).abs() <= round(exact[d]),
                        "{g:?} vs {exact:?}"
                    );
                }
            }
        }
    }
}
