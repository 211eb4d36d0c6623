//! # isph-neighbours
//!
//! Fixed-radius neighbour search by a cell-linked list (Hockney & Eastwood
//! 1988; Monaghan 2005 doi:10.1088/0034-4885/68/8/R01 §7), with periodic
//! images by the minimum-image convention, returning a CSR
//! [`NeighbourList`], plus a Morton (Z-order) [`spatial_order`] used to keep
//! particles spatially sorted for cache locality.
//!
//! *Targets* (particles that need neighbour lists: fluid) and *sources*
//! (everything they interact with: fluid, buffers, wall images) are separate
//! sets, so ghost particles never need lists of their own. When targets are a
//! prefix of the sources, pass `exclude_self = true` to drop the pair a–a.
//!
//! Pair predicate: `|r_ab| < cutoff` (strict), with `cutoff` either uniform
//! or `κ (h_a + h_b)/2` per pair ([`Cutoff`]). The list stores, per pair,
//! the source index, the minimum-image displacement `r_ab = r_a − r_b` and
//! its length.
//!
//! Determinism: within each target the neighbours appear in a fixed order
//! (cell order, then source index), independent of the number of threads.
//!
//! Validation status: unit-tested against brute force on random, clustered,
//! lattice (pairs exactly at the cut-off) and edge-hugging sets up to 10⁵
//! particles, periodic and not.
//!
//! # Example
//!
//! A box periodic along x only: the pair across the periodic boundary is
//! found, with its minimum-image displacement; the same gap across the
//! non-periodic boundary is not a pair.
//!
//! ```rust
//! use glam::DVec2;
//! use isph_core::Domain;
//! use isph_neighbours::{build, Cutoff};
//!
//! let domain = Domain::new(DVec2::ZERO, DVec2::ONE, [true, false]).unwrap();
//! let pos = [
//!     DVec2::new(0.02, 0.5), // 0: next to x = 0 …
//!     DVec2::new(0.97, 0.5), // 1: … and its neighbour through x = 1
//!     DVec2::new(0.5, 0.02), // 2: next to y = 0 …
//!     DVec2::new(0.5, 0.97), // 3: … and not a neighbour through y = 1
//!     DVec2::new(0.5, 0.5),  // 4: alone
//! ];
//! // every particle is a target and a source; drop the pairs a–a
//! let nl = build(&pos, &pos, &domain, Cutoff::Uniform(0.1), true).unwrap();
//!
//! // CSR layout: the pairs of target a are nl.range(a)
//! assert_eq!(nl.n_targets(), 5);
//! assert_eq!(nl.n_pairs(), 2); // 0–1 and 1–0
//! let k = nl.range(0);
//! assert_eq!(&nl.index[k.clone()], &[1]);
//! // r_01 = r_0 − r_1 with the period added: (0.02 − 0.97 + 1, 0)
//! let r = nl.r_ab[k.start];
//! // the period shift rounds in the last bits of 0.05
//! assert!((r - DVec2::new(0.05, 0.0)).length() < 1e-12, "{r}");
//! assert_eq!(nl.dist[k.start], r.length());
//! assert_eq!(&nl.index[nl.range(1)], &[0]);
//! assert_eq!(nl.r_ab[nl.range(1).start], -r); // antisymmetric
//! assert!(nl.range(2).is_empty() && nl.range(3).is_empty() && nl.range(4).is_empty());
//! ```

use glam::DVec2;
use isph_core::Domain;
use rayon::prelude::*;

/// Errors of the neighbour search.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum NeighbourError {
    /// The cut-off radius is not positive and finite.
    #[error("neighbour cut-off radius must be positive and finite, got {0}")]
    InvalidCutoff(f64),
    /// A periodic axis is shorter than two cut-off radii, so a particle could
    /// see two images of the same neighbour.
    #[error("periodic axis {axis} has length {length}, shorter than twice the cut-off {cutoff}: enlarge the domain or reduce h")]
    PeriodicAxisTooShort {
        axis: usize,
        length: f64,
        cutoff: f64,
    },
    /// A position is NaN or infinite.
    #[error("particle {index} has a non-finite position {pos:?}")]
    NonFinitePosition { index: usize, pos: DVec2 },
    /// Per-particle smoothing lengths do not match the particle counts.
    #[error("smoothing-length arrays have {got} entries, expected {expected}")]
    LengthMismatch { got: usize, expected: usize },
    /// The grid would need more cells than can be addressed.
    #[error(
        "particle cloud spans {cells} cells of size {cell}: positions far outside the domain?"
    )]
    GridTooLarge { cells: f64, cell: f64 },
}

/// Pair cut-off radius.
#[derive(Debug, Clone, Copy)]
pub enum Cutoff<'a> {
    /// The same radius for every pair.
    Uniform(f64),
    /// `kappa * (h_a + h_b) / 2` with per-target and per-source smoothing lengths.
    VariableH {
        kappa: f64,
        h_target: &'a [f64],
        h_source: &'a [f64],
    },
}

/// CSR neighbour list: the neighbours of target `a` are entries
/// `offsets[a]..offsets[a+1]` of `index` (source indices), `r_ab` and `dist`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct NeighbourList {
    pub offsets: Vec<usize>,
    pub index: Vec<u32>,
    pub r_ab: Vec<DVec2>,
    pub dist: Vec<f64>,
}

impl NeighbourList {
    /// Number of targets.
    #[inline]
    pub fn n_targets(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }
    /// Total number of stored pairs.
    #[inline]
    pub fn n_pairs(&self) -> usize {
        self.index.len()
    }
    /// Pair range of target `a`.
    #[inline]
    pub fn range(&self, a: usize) -> std::ops::Range<usize> {
        self.offsets[a]..self.offsets[a + 1]
    }

    /// Keep only the pairs `(a, index[k])` for which
    /// `keep(a, index[k], r_ab[k])` holds, preserving the order within each
    /// target (e.g. to hide a segmented-boundary image from targets of
    /// another segment). O(pairs), in place, sequential (deterministic).
    pub fn retain_pairs(&mut self, mut keep: impl FnMut(usize, u32, DVec2) -> bool) {
        let mut w = 0;
        let mut start = 0;
        for a in 0..self.n_targets() {
            let end = self.offsets[a + 1];
            for k in start..end {
                if keep(a, self.index[k], self.r_ab[k]) {
                    self.index[w] = self.index[k];
                    self.r_ab[w] = self.r_ab[k];
                    self.dist[w] = self.dist[k];
                    w += 1;
                }
            }
            start = end;
            self.offsets[a + 1] = w;
        }
        self.index.truncate(w);
        self.r_ab.truncate(w);
        self.dist.truncate(w);
    }
}

/// Uniform cell grid over a bounding box, sources bucketed by a counting sort.
struct Grid {
    origin: DVec2,
    cell: DVec2,
    n: [i64; 2],
    periodic: [bool; 2],
    start: Vec<u32>,
    items: Vec<u32>,
    /// Source positions in cell order (`sorted[k]` is `sources[items[k]]`).
    sorted: Vec<DVec2>,
    /// Periodic length per axis (0 on non-periodic axes).
    period: DVec2,
}

impl Grid {
    fn new(sources: &[DVec2], domain: &Domain, cutoff: f64) -> Result<Self, NeighbourError> {
        let mut lo = DVec2::splat(f64::INFINITY);
        let mut hi = DVec2::splat(f64::NEG_INFINITY);
        for (i, p) in sources.iter().enumerate() {
            if !p.is_finite() {
                return Err(NeighbourError::NonFinitePosition { index: i, pos: *p });
            }
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        if sources.is_empty() {
            lo = domain.lo;
            hi = domain.hi;
        }
        let mut origin = DVec2::ZERO;
        let mut cell = DVec2::ZERO;
        let mut n = [0i64; 2];
        for ax in 0..2 {
            if domain.periodic[ax] {
                let len = domain.size()[ax];
                if len < 2.0 * cutoff {
                    return Err(NeighbourError::PeriodicAxisTooShort {
                        axis: ax,
                        length: len,
                        cutoff,
                    });
                }
                let nc = (len / cutoff).floor().max(1.0);
                n[ax] = nc as i64;
                cell[ax] = len / nc;
                origin[ax] = domain.lo[ax];
            } else {
                let span = (hi[ax] - lo[ax]).max(0.0);
                let cells = (span / cutoff).floor() + 1.0;
                if cells > 1e7 {
                    return Err(NeighbourError::GridTooLarge {
                        cells,
                        cell: cutoff,
                    });
                }
                n[ax] = cells as i64;
                cell[ax] = cutoff;
                origin[ax] = lo[ax];
            }
        }
        if (n[0] as f64) * (n[1] as f64) > 2e8 {
            return Err(NeighbourError::GridTooLarge {
                cells: (n[0] * n[1]) as f64,
                cell: cutoff,
            });
        }
        let period = DVec2::new(
            if domain.periodic[0] {
                domain.size().x
            } else {
                0.0
            },
            if domain.periodic[1] {
                domain.size().y
            } else {
                0.0
            },
        );
        let mut g = Grid {
            origin,
            cell,
            n,
            periodic: domain.periodic,
            start: Vec::new(),
            items: Vec::new(),
            sorted: Vec::new(),
            period,
        };
        let ncell = (n[0] * n[1]) as usize;
        let keys: Vec<u32> = sources.par_iter().map(|p| g.key(g.coords(*p))).collect();
        let mut count = vec![0u32; ncell + 1];
        for &k in &keys {
            count[k as usize + 1] += 1;
        }
        for c in 0..ncell {
            count[c + 1] += count[c];
        }
        let mut fill = count.clone();
        let mut items = vec![0u32; sources.len()];
        for (i, &k) in keys.iter().enumerate() {
            let slot = &mut fill[k as usize];
            items[*slot as usize] = i as u32;
            *slot += 1;
        }
        g.sorted = items.iter().map(|&i| sources[i as usize]).collect();
        g.start = count;
        g.items = items;
        Ok(g)
    }

    /// Cell coordinates, clamped into the grid (periodic axes wrap).
    #[inline]
    fn coords(&self, p: DVec2) -> [i64; 2] {
        let mut c = [0i64; 2];
        for ax in 0..2 {
            let f = ((p[ax] - self.origin[ax]) / self.cell[ax]).floor();
            let i = if f.is_finite() { f as i64 } else { 0 };
            c[ax] = if self.periodic[ax] {
                wrap_index(i, self.n[ax])
            } else {
                i.clamp(0, self.n[ax] - 1)
            };
        }
        c
    }

    #[inline]
    fn key(&self, c: [i64; 2]) -> u32 {
        (c[1] * self.n[0] + c[0]) as u32
    }

    /// Distinct cell indices along one axis around `c` (fixed ascending
    /// order), each with its periodic image shift in periods (`i_unwrapped =
    /// i + shift·n`). With fewer than 3 cells on a periodic axis the shift is
    /// ambiguous and reported as `None` (the caller falls back to the
    /// minimum image).
    fn axis_cells(&self, ax: usize, c: i64, out: &mut [(i64, Option<i64>); 3]) -> usize {
        let mut k = 0;
        for d in -1..=1 {
            let u = c + d;
            let (i, shift) = if self.periodic[ax] {
                let i = wrap_index(u, self.n[ax]);
                (
                    i,
                    if self.n[ax] >= 3 {
                        // (u − i)/n, which is 0 or ±1 unless u is far out
                        let (d, n) = (u - i, self.n[ax]);
                        Some(if d == 0 {
                            0
                        } else if d == n {
                            1
                        } else if d == -n {
                            -1
                        } else {
                            d / n
                        })
                    } else {
                        None
                    },
                )
            } else if u < 0 || u >= self.n[ax] {
                continue;
            } else {
                (u, Some(0))
            };
            if !out[..k].iter().any(|o| o.0 == i) {
                out[k] = (i, shift);
                k += 1;
            }
        }
        out[..k].sort_unstable_by_key(|o| o.0);
        k
    }
}

/// `i.rem_euclid(n)`, by comparisons in the common case `-n ≤ i < 2n` (an
/// integer division per call is a measurable part of the search).
#[inline(always)]
fn wrap_index(i: i64, n: i64) -> i64 {
    if (0..n).contains(&i) {
        i
    } else if i < 0 && i >= -n {
        i + n
    } else if i >= n && i < 2 * n {
        i - n
    } else {
        i.rem_euclid(n)
    }
}

/// Cell coordinates for a target that may lie outside the source box along a
/// non-periodic axis; returns None when no source cell can be within reach.
fn target_cell(g: &Grid, p: DVec2) -> Option<[i64; 2]> {
    let mut c = [0i64; 2];
    for ax in 0..2 {
        let f = ((p[ax] - g.origin[ax]) / g.cell[ax]).floor();
        let i = f as i64;
        if g.periodic[ax] {
            c[ax] = wrap_index(i, g.n[ax]);
        } else {
            if i < -1 || i > g.n[ax] {
                return None;
            }
            c[ax] = i; // may be -1 or n: axis_cells drops out-of-grid cells
        }
    }
    Some(c)
}

/// Build the neighbour list of `targets` among `sources`.
///
/// Positions along periodic axes must already be wrapped into the domain
/// (see [`Domain::wrap`]). Cost O(N) for bounded density; parallel over
/// targets. See [`NeighbourSearch::build_into`] to reuse the buffers between
/// builds.
pub fn build(
    targets: &[DVec2],
    sources: &[DVec2],
    domain: &Domain,
    cutoff: Cutoff<'_>,
    exclude_self: bool,
) -> Result<NeighbourList, NeighbourError> {
    let mut nl = NeighbourList::default();
    NeighbourSearch::new().build_into(&mut nl, targets, sources, domain, cutoff, exclude_self)?;
    Ok(nl)
}

/// Targets per parallel task of the search.
const CHUNK: usize = 256;

/// Pairs found for one chunk of targets: the sources of the first `used`
/// entries of `index`; the array is longer (scratch for the candidates of
/// the next target). Displacements are recomputed when the chunk is copied
/// into the list, so the scan writes 4 bytes per candidate instead of 28.
#[derive(Debug, Default)]
struct Part {
    counts: Vec<u32>,
    used: usize,
    index: Vec<u32>,
}

impl Part {
    /// Grow the array to at least `len` entries (amortised doubling; the
    /// buffers are kept from build to build).
    fn ensure(&mut self, len: usize) {
        if self.index.len() < len {
            let len = len.max(2 * self.index.len()).max(1024);
            self.index.resize(len, 0);
        }
    }
}

/// Reusable work buffers of the neighbour search (per-chunk pair buffers).
/// Keeping one between the builds of a time loop, together with the output
/// [`NeighbourList`], avoids reallocating (and page-faulting) tens of MB per
/// build.
#[derive(Debug, Default)]
pub struct NeighbourSearch {
    parts: Vec<Part>,
}

impl NeighbourSearch {
    /// Empty buffers.
    pub fn new() -> Self {
        Self::default()
    }

    /// [`build`] into `nl`, reusing its arrays and these buffers. The result
    /// is identical to [`build`]'s. On error `nl` is left unspecified.
    pub fn build_into(
        &mut self,
        nl: &mut NeighbourList,
        targets: &[DVec2],
        sources: &[DVec2],
        domain: &Domain,
        cutoff: Cutoff<'_>,
        exclude_self: bool,
    ) -> Result<(), NeighbourError> {
        let rmax = match cutoff {
            Cutoff::Uniform(r) => r,
            Cutoff::VariableH {
                kappa,
                h_target,
                h_source,
            } => {
                if h_target.len() != targets.len() {
                    return Err(NeighbourError::LengthMismatch {
                        got: h_target.len(),
                        expected: targets.len(),
                    });
                }
                if h_source.len() != sources.len() {
                    return Err(NeighbourError::LengthMismatch {
                        got: h_source.len(),
                        expected: sources.len(),
                    });
                }
                let ht = h_target.iter().cloned().fold(0.0, f64::max);
                let hs = h_source.iter().cloned().fold(0.0, f64::max);
                kappa * 0.5 * (ht + hs)
            }
        };
        if !(rmax.is_finite() && rmax > 0.0) {
            return Err(NeighbourError::InvalidCutoff(rmax));
        }
        for (i, p) in targets.iter().enumerate() {
            if !p.is_finite() {
                return Err(NeighbourError::NonFinitePosition { index: i, pos: *p });
            }
        }
        let grid = Grid::new(sources, domain, rmax)?;
        let nchunks = targets.len().div_ceil(CHUNK);
        self.parts.resize_with(nchunks, Part::default);
        let parts = &mut self.parts[..nchunks];
        let rc2 = match cutoff {
            Cutoff::Uniform(_) => Rc2::Uniform(rmax * rmax),
            Cutoff::VariableH {
                kappa,
                h_target,
                h_source,
            } => Rc2::Variable {
                kappa,
                h_target,
                h_source,
            },
        };
        scan_all(&grid, domain, targets, exclude_self, parts, rc2);
        let parts = &self.parts[..nchunks];

        let total: usize = parts.iter().map(|p| p.used).sum();
        nl.offsets.clear();
        nl.offsets.reserve(targets.len() + 1);
        nl.offsets.push(0);
        let mut acc = 0usize;
        for p in parts {
            for c in &p.counts {
                acc += *c as usize;
                nl.offsets.push(acc);
            }
        }
        // concatenate the chunks in parallel into disjoint slices of the final
        // arrays (every entry is overwritten, so stale contents do not matter),
        // with the displacement of every kept pair recomputed: for a pair
        // within the cut-off (< L/2) the minimum image equals the shifted
        // difference of the scan exactly
        nl.index.resize(total, 0);
        nl.r_ab.resize(total, DVec2::ZERO);
        nl.dist.resize(total, 0.0);
        let lens = || parts.iter().map(|p| p.used);
        let slices: Vec<_> = parts
            .iter()
            .zip(isph_core::split_lengths_mut(&mut nl.index, lens()))
            .zip(isph_core::split_lengths_mut(&mut nl.r_ab, lens()))
            .zip(isph_core::split_lengths_mut(&mut nl.dist, lens()))
            .map(|(((p, i), r), d)| (p, i, r, d))
            .collect();
        slices
            .into_par_iter()
            .enumerate()
            .for_each(|(ci, (p, i, r, d))| {
                i.copy_from_slice(&p.index[..p.used]);
                let mut k = 0;
                for (a, &c) in (ci * CHUNK..).zip(&p.counts) {
                    let pa = targets[a];
                    for _ in 0..c {
                        let rab = domain.min_image(pa - sources[i[k] as usize]);
                        r[k] = rab;
                        d[k] = rab.length_squared().sqrt();
                        k += 1;
                    }
                }
            });
        Ok(())
    }
}

/// Squared pair cut-off.
#[derive(Clone, Copy)]
enum Rc2<'a> {
    Uniform(f64),
    Variable {
        kappa: f64,
        h_target: &'a [f64],
        h_source: &'a [f64],
    },
}

/// Scan every chunk of targets; the cut-off variant is dispatched once here
/// so that the candidate loop is specialised for it.
fn scan_all(
    grid: &Grid,
    domain: &Domain,
    targets: &[DVec2],
    exclude_self: bool,
    parts: &mut [Part],
    rc2: Rc2<'_>,
) {
    fn run(
        grid: &Grid,
        domain: &Domain,
        targets: &[DVec2],
        exclude_self: bool,
        parts: &mut [Part],
        rc2: impl Fn(usize, usize) -> f64 + Sync,
    ) {
        parts
            .par_iter_mut()
            .zip(targets.par_chunks(CHUNK))
            .enumerate()
            .for_each(|(ci, (part, chunk))| {
                scan_chunk(grid, domain, ci * CHUNK, chunk, exclude_self, part, &rc2)
            });
    }
    match rc2 {
        Rc2::Uniform(r2) => run(grid, domain, targets, exclude_self, parts, move |_, _| r2),
        Rc2::Variable {
            kappa,
            h_target,
            h_source,
        } => run(grid, domain, targets, exclude_self, parts, |a, b| {
            let rc = kappa * 0.5 * (h_target[a] + h_source[b]);
            rc * rc
        }),
    }
}

/// Pairs of the targets `chunk` (global index of the first: `a0`) into `part`.
#[inline(always)]
fn scan_chunk(
    grid: &Grid,
    domain: &Domain,
    a0: usize,
    chunk: &[DVec2],
    exclude_self: bool,
    part: &mut Part,
    rc2: &impl Fn(usize, usize) -> f64,
) {
    part.counts.clear();
    part.used = 0;
    for (k, &pa) in chunk.iter().enumerate() {
        let a = a0 + k;
        let before = part.used;
        if let Some(c) = target_cell(grid, pa) {
            let (mut xs, mut ys) = ([(0i64, None); 3], [(0i64, None); 3]);
            let nx = grid.axis_cells(0, c[0], &mut xs);
            let ny = grid.axis_cells(1, c[1], &mut ys);
            // room for every candidate: the loop below writes each one and
            // advances only past the accepted (no unpredictable branch)
            let mut ncand = 0;
            for &(cy, _) in &ys[..ny] {
                for &(cx, _) in &xs[..nx] {
                    let key = grid.key([cx, cy]) as usize;
                    ncand += (grid.start[key + 1] - grid.start[key]) as usize;
                }
            }
            part.ensure(part.used + ncand);
            let mut used = part.used;
            let index = &mut part.index[..];
            for &(cy, sy) in &ys[..ny] {
                for &(cx, sx) in &xs[..nx] {
                    let key = grid.key([cx, cy]) as usize;
                    let (s0, s1) = (grid.start[key] as usize, grid.start[key + 1] as usize);
                    let items = &grid.items[s0..s1];
                    let sorted = &grid.sorted[s0..s1];
                    // r_ab = (r_a − r_b) − shift·L equals the minimum image exactly
                    // (Domain::min_image subtracts L·round(d/L) = L·shift);
                    // subtracting a zero shift is exact
                    let shift = match (sx, sy) {
                        (Some(x), Some(y)) => Some(DVec2::new(x as f64, y as f64) * grid.period),
                        _ => None,
                    };
                    let mut put = |bu: usize, rab: DVec2| {
                        let d2 = rab.length_squared();
                        let keep = d2 < rc2(a, bu) && !(exclude_self && bu == a);
                        index[used] = bu as u32;
                        used += usize::from(keep);
                    };
                    match shift {
                        Some(s) => {
                            for (&bu, &pb) in items.iter().zip(sorted) {
                                put(bu as usize, pa - pb - s);
                            }
                        }
                        None => {
                            for (&bu, &pb) in items.iter().zip(sorted) {
                                put(bu as usize, domain.min_image(pa - pb));
                            }
                        }
                    }
                }
            }
            part.used = used;
        }
        part.counts.push((part.used - before) as u32);
    }
}

/// Interleave the low 32 bits of x and y (Morton / Z-order key).
#[inline]
fn morton(x: u32, y: u32) -> u64 {
    fn spread(v: u32) -> u64 {
        let mut v = v as u64;
        v = (v | (v << 16)) & 0x0000_FFFF_0000_FFFF;
        v = (v | (v << 8)) & 0x00FF_00FF_00FF_00FF;
        v = (v | (v << 4)) & 0x0F0F_0F0F_0F0F_0F0F;
        v = (v | (v << 2)) & 0x3333_3333_3333_3333;
        v = (v | (v << 1)) & 0x5555_5555_5555_5555;
        v
    }
    spread(x) | (spread(y) << 1)
}

/// Permutation that orders particles along a Morton curve over cells of size
/// `cell` (ties broken by the old index, so the order is deterministic).
/// New particle `i` is old particle `perm[i]` (see `Particles::permute`).
pub fn spatial_order(pos: &[DVec2], cell: f64) -> Vec<u32> {
    if pos.is_empty() {
        return Vec::new();
    }
    let lo = pos
        .iter()
        .fold(DVec2::splat(f64::INFINITY), |a, p| a.min(*p));
    let cell = if cell > 0.0 && cell.is_finite() {
        cell
    } else {
        1.0
    };
    let mut keys: Vec<(u64, u32)> = pos
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            let c = ((*p - lo) / cell).floor();
            let cx = if c.x.is_finite() {
                c.x.clamp(0.0, u32::MAX as f64) as u32
            } else {
                0
            };
            let cy = if c.y.is_finite() {
                c.y.clamp(0.0, u32::MAX as f64) as u32
            } else {
                0
            };
            (morton(cx, cy), i as u32)
        })
        .collect();
    keys.par_sort_unstable();
    keys.into_iter().map(|(_, i)| i).collect()
}

#[cfg(test)]
mod tests;

/// Recompute the stored displacements and distances of an existing list for
/// moved particles (same pairs, new geometry). Used between a full rebuild
/// and the end of a step (particle shifting after the move), where
/// displacements are a small fraction of the support.
pub fn refresh_geometry(
    nl: &mut NeighbourList,
    targets: &[DVec2],
    sources: &[DVec2],
    domain: &Domain,
) {
    let offsets = &nl.offsets;
    let index = &nl.index;
    let n = targets.len().min(offsets.len().saturating_sub(1));
    // split the pair arrays per block of targets so each block writes its own slice
    let starts: Vec<usize> = (0..n).step_by(CHUNK).collect();
    let lens = || {
        starts
            .iter()
            .map(|&a0| offsets[(a0 + CHUNK).min(n)] - offsets[a0])
    };
    let r_chunks = isph_core::split_lengths_mut(&mut nl.r_ab, lens());
    let d_chunks = isph_core::split_lengths_mut(&mut nl.dist, lens());
    r_chunks
        .into_par_iter()
        .zip(d_chunks)
        .zip(&starts)
        .for_each(|((r, d), &a0)| {
            let base = offsets[a0];
            for a in a0..(a0 + CHUNK).min(n) {
                let pa = targets[a];
                for k in offsets[a]..offsets[a + 1] {
                    let v = domain.min_image(pa - sources[index[k] as usize]);
                    r[k - base] = v;
                    d[k - base] = v.length();
                }
            }
        });
}
