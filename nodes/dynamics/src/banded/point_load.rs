//! Point loads on the band: sparse rows of a mostly-zero band, the forward
//! substitution of a load at a few rows (cut where it has decayed) and its
//! fixed-size kernels for the track's bandwidth.

use super::*;

/// A [`BandedSpd`]'s band by rows, its non-zeros only (both triangles), for
/// a product with a band that is mostly zeros: the track's damping (pads
/// and ballast only) has ~1 non-zero a row of the band's 9, two in each
/// row that has any.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SparseRows {
    /// The rows with other than two non-zeros, ascending, and where their
    /// entries start in `col`/`val` (one more: the end).
    rows: Vec<usize>,
    start: Vec<usize>,
    col: Vec<usize>,
    val: Vec<f64>,
    /// The rows with two, ascending: (row, columns, values), summed without
    /// the general rows' indirection (a pad's rail and sleeper rows).
    two: Vec<(usize, [usize; 2], [f64; 2])>,
}

impl SparseRows {
    pub fn of(a: &BandedSpd) -> SparseRows {
        let (n, bw) = (a.n(), a.half_bandwidth());
        let mut out = SparseRows::default();
        let mut entries = Vec::new();
        for i in 0..n {
            entries.clear();
            for j in i.saturating_sub(bw)..(i + bw + 1).min(n) {
                let v = a.get(i, j);
                if v != 0.0 {
                    entries.push((j, v));
                }
            }
            match entries[..] {
                [] => {}
                [(j0, v0), (j1, v1)] => out.two.push((i, [j0, j1], [v0, v1])),
                _ => {
                    out.rows.push(i);
                    out.start.push(out.col.len());
                    for &(j, v) in &entries {
                        out.col.push(j);
                        out.val.push(v);
                    }
                }
            }
        }
        out.start.push(out.col.len());
        out
    }

    /// y_i += Σ_j A(i, j) x_j (j ascending, onto 0.0, then added to y_i)
    /// for the rows i in `rows`.
    pub fn mul_add_rows(&self, x: &[f64], y: &mut [f64], rows: std::ops::Range<usize>) {
        let first = self.rows.partition_point(|&i| i < rows.start);
        let last = self.rows.partition_point(|&i| i < rows.end);
        for r in first..last {
            let e = self.start[r]..self.start[r + 1];
            let mut s = 0.0;
            for (j, v) in self.col[e.clone()].iter().zip(&self.val[e]) {
                s += v * x[*j];
            }
            y[self.rows[r]] += s;
        }
        let first = self.two.partition_point(|e| e.0 < rows.start);
        let last = self.two.partition_point(|e| e.0 < rows.end);
        for &(i, [j0, j1], [v0, v1]) in &self.two[first..last] {
            // The general rows' sum written out: ((0 + v₀x₀) + v₁x₁).
            let s = 0.0 + v0 * x[j0] + v1 * x[j1];
            y[i] += s;
        }
    }
}

/// L⁻¹ b of a right-hand side with a few non-zeros (a point load on the
/// band): rows `start..start + values.len()`, zero before them and, past
/// them, decayed below 1e-20 of its largest entry and set to zero (as Y's
/// fill: far below round-off). A diagonally dominant band makes it short:
/// ~90 rows for the track's matrices, against thousands of active rows.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ForwardColumn {
    pub start: usize,
    pub values: Vec<f64>,
}

impl ForwardColumn {
    pub fn rows(&self) -> std::ops::Range<usize> {
        self.start..self.start + self.values.len()
    }

    /// Σ self_i · x_i, with `x` indexed by row.
    pub fn dot_rows(&self, x: &[f64]) -> f64 {
        self.values
            .iter()
            .zip(&x[self.rows()])
            .map(|(a, b)| a * b)
            .sum()
    }

    /// Σ self_i · other_i over the rows both hold.
    pub fn dot(&self, other: &ForwardColumn) -> f64 {
        let (a, b) = (self.rows(), other.rows());
        let (lo, hi) = (a.start.max(b.start), a.end.min(b.end));
        if lo >= hi {
            return 0.0;
        }
        self.values[lo - a.start..hi - a.start]
            .iter()
            .zip(&other.values[lo - b.start..hi - b.start])
            .map(|(x, y)| x * y)
            .sum()
    }

    /// out_i += k · self_i, with `out` indexed by row.
    pub fn add_scaled_to(&self, k: f64, out: &mut [f64]) {
        crate::simd::axpy(k, &self.values, &mut out[self.rows()]);
    }
}

/// A point load's right-hand side: its weights on the rows from `r0` (a
/// wheel's span a few rows: no allocation for them).
pub(super) struct SparseLoad {
    pub(super) r0: usize,
    pub(super) near: [f64; 8],
    pub(super) far: Vec<f64>,
    pub(super) span: usize,
}

impl SparseLoad {
    /// The load of `entries` (rows in `active`), None without entries.
    pub(super) fn of(
        entries: &[(usize, f64)],
        active: &std::ops::Range<usize>,
    ) -> Option<SparseLoad> {
        let r0 = entries.iter().map(|e| e.0).min()?;
        let r1 = entries.iter().map(|e| e.0).max().unwrap_or(r0);
        assert!(
            active.contains(&r0) && active.contains(&r1),
            "a point load on rows {r0}..={r1} outside the active rows {active:?}"
        );
        let span = r1 + 1 - r0;
        let mut load = SparseLoad {
            r0,
            near: [0.0; 8],
            far: Vec::new(),
            span,
        };
        let b: &mut [f64] = if span <= load.near.len() {
            &mut load.near[..span]
        } else {
            load.far.resize(span, 0.0);
            &mut load.far
        };
        for &(i, w) in entries {
            b[i - r0] += w;
        }
        Some(load)
    }

    pub(super) fn b(&self) -> &[f64] {
        if self.span <= self.near.len() {
            &self.near[..self.span]
        } else {
            &self.far
        }
    }
}

/// A half-bandwidth-4 column's substitution past its right-hand side's
/// rows: the last four values, the peak, the run of negligible values,
/// the next row.
pub(super) struct Fill {
    pub(super) q: [f64; 4],
    pub(super) peak: f64,
    pub(super) small: usize,
    pub(super) row: usize,
    pub(super) done: bool,
}

/// [`BorderedCholesky::forward_sparse`] at half-bandwidth 4, the rows of
/// the right-hand side (the last four values ride in registers; the same
/// operations as the general loop, with exact zeros before the first row).
#[inline(always)]
pub(super) fn bw4_loaded(band: &BandedSpd, load: &SparseLoad, out: &mut ForwardColumn) -> Fill {
    let (b, r0, end) = (load.b(), load.r0, band.hi);
    let (mut q0, mut q1, mut q2, mut q3) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    out.start = r0;
    out.values.clear();
    out.values.reserve(128);
    let loaded = (r0 + b.len()).min(end);
    for (i, bi) in (r0..loaded).zip(b) {
        let f = &band.fwd[i * 4..i * 4 + 4];
        // As forward_rows: the zeros before r0 subtract exact zeros.
        let t = (-f[2]).mul_add(
            q2,
            (-f[1]).mul_add(q1, (-f[0]).mul_add(q0, bi * band.inv_diag[i])),
        );
        let y = (-f[3]).mul_add(q3, t);
        out.values.push(y);
        (q0, q1, q2, q3) = (q1, q2, q3, y);
    }
    Fill {
        q: [q0, q1, q2, q3],
        peak: out.values.iter().fold(0.0f64, |p, y| p.max(y.abs())),
        small: 0,
        row: loaded,
        done: loaded >= end,
    }
}

/// One row past the right-hand side (b = +0 there, as the general loop's
/// b_i·(1/L(i,i))); done when TRACK_BW values in a row are negligible
/// (those dropped) or at the active rows' end.
#[inline(always)]
pub(super) fn bw4_fill_row(band: &BandedSpd, s: &mut Fill, out: &mut ForwardColumn) {
    let i = s.row;
    let f = &band.fwd[i * 4..i * 4 + 4];
    let [q0, q1, q2, q3] = s.q;
    let t = (-f[2]).mul_add(q2, (-f[1]).mul_add(q1, (-f[0]).mul_add(q0, 0.0)));
    let y = (-f[3]).mul_add(q3, t);
    out.values.push(y);
    s.q = [q1, q2, q3, y];
    let a = y.abs();
    s.peak = s.peak.max(a);
    if a <= POINT_LOAD_CUT * s.peak {
        s.small += 1;
        if s.small == TRACK_BW {
            out.values.truncate(out.values.len() - s.small);
            s.done = true;
            return;
        }
    } else {
        s.small = 0;
    }
    s.row += 1;
    s.done = s.row >= band.hi;
}
