//! The bordered system "banded track + a few dense bridge modes": the
//! matrix, and its factor (L, Y = L⁻¹E and the Schur complement's Cholesky).

use super::point_load::{bw4_fill_row, bw4_loaded, Fill, SparseLoad};
use super::*;

/// [B E; Eᵀ D] with B banded (n×n), E dense (n×m) but non-zero only in the
/// rows `border_start..border_end`, D dense (m×m). With B = L Lᵀ and
/// Y = L⁻¹E (zero above `border_start`, so a forward substitution from there),
/// the Schur complement is S = D − YᵀY: no backward solves for the border.
///
/// With active rows `lo..hi` in B (`band.set_active`), `factor` and the
/// factor's `solve_in_place` work on [B_aa E_a; E_aᵀ D]: the other rows are
/// held fixed. [`BorderedSpd::factor`] consumes the matrix and gives a
/// [`BorderedCholesky`], the only one that solves.
#[derive(Debug, Clone)]
pub struct BorderedSpd {
    pub band: BandedSpd,
    pub border: DMatrix<f64>,
    pub corner: DMatrix<f64>,
    /// First row where `border` may be non-zero.
    pub border_start: usize,
    /// One past the last row where `border` may be non-zero.
    pub border_end: usize,
    y: DMatrix<f64>,
    /// The rows where Y is non-zero (set by `factor`).
    fill: std::ops::Range<usize>,
    schur: Option<nalgebra::Cholesky<f64, nalgebra::Dyn>>,
}

impl BorderedSpd {
    pub fn zeros(n: usize, half_bandwidth: usize, m: usize) -> Self {
        BorderedSpd {
            band: BandedSpd::zeros(n, half_bandwidth),
            border: DMatrix::zeros(n, m),
            corner: DMatrix::zeros(m, m),
            border_start: 0,
            border_end: n,
            y: DMatrix::zeros(n, m),
            fill: 0..n,
            schur: None,
        }
    }

    pub fn n(&self) -> usize {
        self.band.n
    }

    pub fn m(&self) -> usize {
        self.corner.nrows()
    }

    /// Make this (unfactored) `src` on the rows `rows` and on the border
    /// rows, with `rows` active: a step's matrix is refreshed without copying
    /// the rows it holds fixed. Other rows keep stale values, never read.
    pub fn copy_active_from(&mut self, src: &BorderedSpd, rows: std::ops::Range<usize>) {
        assert_eq!(
            (self.n(), self.m()),
            (src.n(), src.m()),
            "copy between different shapes"
        );
        let (n, w) = (self.n(), self.band.bw + 1);
        for r in [rows.clone(), src.border_rows()] {
            self.band.data[r.start * w..r.end * w]
                .copy_from_slice(&src.band.data[r.start * w..r.end * w]);
        }
        // The border is zero off its rows in both (their shapes agree and
        // nothing adds to it there): only its rows are copied.
        let r = src.border_rows();
        for c in 0..self.m() {
            let (d, s) = (self.border.as_mut_slice(), src.border.as_slice());
            d[c * n + r.start..c * n + r.end].copy_from_slice(&s[c * n + r.start..c * n + r.end]);
        }
        self.corner.copy_from(&src.corner);
        self.border_start = src.border_start;
        self.border_end = src.border_end;
        self.band.set_active(rows.start, rows.end);
        self.schur = None;
    }

    /// The rows where `border` may be non-zero.
    pub fn border_rows(&self) -> std::ops::Range<usize> {
        let n = self.n();
        let r0 = self.border_start.min(n);
        r0..self.border_end.clamp(r0, n)
    }

    /// Rows where Y = L⁻¹E may be non-zero: from the border's first active
    /// row to the end of the active rows (the fill of the substitution).
    fn fill_bound(&self) -> std::ops::Range<usize> {
        let a = self.band.active();
        let r0 = self.border_start.max(a.start);
        if r0 >= self.border_end.min(a.end) {
            return a.end..a.end;
        }
        r0..a.end
    }

    /// Factor B, then form and factor the Schur complement.
    pub fn factor(mut self) -> Result<BorderedCholesky, DynamicsError> {
        self.factor_in_place()?;
        Ok(BorderedCholesky(self))
    }

    with_fma!(fn factor_in_place / factor_fma => factor_body(&mut self) -> Result<(), DynamicsError>);

    #[inline(always)]
    pub(crate) fn factor_body(&mut self) -> Result<(), DynamicsError> {
        self.band.factor_in_place()?;
        self.factor_border_body()
    }

    with_fma!(fn factor_border / factor_border_fma => factor_border_body(&mut self) -> Result<(), DynamicsError>);

    /// Y = L⁻¹E and the Schur complement's factor, once L is.
    #[inline(always)]
    pub(crate) fn factor_border_body(&mut self) -> Result<(), DynamicsError> {
        let (n, m) = (self.n(), self.m());
        let bound = self.fill_bound();
        let r1 = self.border_end.min(bound.end);
        let bw = self.band.bw;
        // Forward substitution of every column from the border's first row,
        // the columns side by side (independent dependency chains). Past the
        // border Y decays geometrically (a diagonally dominant band), so once
        // bw rows in a row of a column are below 1e-30 of its largest entry
        // they are set to zero and every later row is exactly zero: a change
        // far below round-off that keeps the fill short and free of
        // denormals.
        let (fwd, inv) = (&self.band.fwd, &self.band.inv_diag);
        let ys = self.y.as_mut_slice();
        let mut peak = vec![0.0f64; m];
        let mut small = vec![0usize; m];
        let mut end = vec![bound.end; m];
        let mut done = vec![false; m];
        let mut live = m;
        for i in bound.clone() {
            if live == 0 {
                break;
            }
            let k0 = i.saturating_sub(bw).max(bound.start);
            let row = &fwd[i * bw + (k0 + bw - i)..(i + 1) * bw];
            for c in 0..m {
                if done[c] {
                    continue;
                }
                let col = &mut ys[c * n..(c + 1) * n];
                let b = if i < r1 { self.border[(i, c)] } else { 0.0 };
                let mut yi = b * inv[i];
                for (a, x) in row.iter().zip(&col[k0..i]) {
                    yi = (-a).mul_add(*x, yi);
                }
                col[i] = yi;
                peak[c] = peak[c].max(yi.abs());
                if i >= r1 && yi.abs() <= 1e-30 * peak[c] {
                    small[c] += 1;
                    if small[c] == bw.max(1) {
                        end[c] = i + 1 - small[c];
                        done[c] = true;
                        live -= 1;
                    }
                } else {
                    small[c] = 0;
                }
            }
        }
        let fill_end = end
            .iter()
            .copied()
            .max()
            .unwrap_or(bound.start)
            .max(bound.start);
        // Zero each column from its cut to the common end (stale values
        // from an earlier factorisation may sit there).
        for (c, &e) in end.iter().enumerate() {
            ys[c * n + e..c * n + fill_end]
                .iter_mut()
                .for_each(|x| *x = 0.0);
        }
        let fill = bound.start..fill_end;
        self.fill = fill.clone();
        if m > 0 {
            let mut s = self.corner.clone();
            let ys = self.y.as_slice();
            for i in 0..m {
                let yi = &ys[i * n + fill.start..i * n + fill.end];
                for j in 0..=i {
                    let yj = &ys[j * n + fill.start..j * n + fill.end];
                    let acc: f64 = yi.iter().zip(yj).map(|(a, b)| a * b).sum();
                    s[(i, j)] -= acc;
                    if i != j {
                        s[(j, i)] -= acc;
                    }
                }
            }
            self.schur = Some(s.cholesky().ok_or(DynamicsError::NotPositiveDefinite {
                index: n,
                pivot: f64::NAN,
            })?);
        }
        Ok(())
    }

    fn solve_factored(&self, top: &mut [f64], bottom: &mut [f64]) {
        self.band.zero_inactive(top);
        self.band.forward_in_place(top, self.band.active().start);
        self.solve_after_forward(top, bottom);
    }

    /// The rest of a solve once `top` holds L⁻¹ of the right-hand side's
    /// top (zero outside the active rows) and `bottom` its bottom.
    fn solve_after_forward(&self, top: &mut [f64], bottom: &mut [f64]) {
        if self.schur.is_some() {
            self.border_answer(top, bottom);
        }
        self.solve_with_modes(top, bottom);
    }

    /// Finish a solve whose forward substitution is done and whose modal
    /// part `modes` is known: top ← L⁻ᵀ(top − Y modes).
    fn solve_with_modes(&self, top: &mut [f64], modes: &[f64]) {
        let n = self.n();
        if self.schur.is_some() {
            let fill = self.fill.clone();
            let ys = self.y.as_slice();
            for (c, zc) in modes.iter().enumerate() {
                // t − a·z is t + (−z)·a to the bit.
                let col = &ys[c * n + fill.start..c * n + fill.end];
                crate::simd::axpy(-zc, col, &mut top[fill.clone()]);
            }
        }
        self.band.backward_in_place(top);
    }

    /// bottom ← S⁻¹(bottom − Yᵀ top), for a `top` that holds L⁻¹ of the
    /// right-hand side's top: the answer's modal part.
    fn border_answer(&self, top: &[f64], bottom: &mut [f64]) {
        let n = self.n();
        let ys = self.y.as_slice();
        let fill = self.fill.clone();
        for (c, g) in bottom.iter_mut().enumerate() {
            *g -= ys[c * n + fill.start..c * n + fill.end]
                .iter()
                .zip(&top[fill.clone()])
                .map(|(a, t)| a * t)
                .sum::<f64>();
        }
        if let Some(s) = &self.schur {
            // In place (`solve` is a copy and this): no vector allocated.
            s.solve_mut(&mut nalgebra::DVectorViewMut::from_slice(
                bottom,
                bottom.len(),
            ));
        }
    }

    /// y += A x (before factorisation).
    pub fn mul_add(
        &self,
        x_top: &[f64],
        x_bottom: &[f64],
        y_top: &mut [f64],
        y_bottom: &mut [f64],
    ) {
        self.mul_add_rows(x_top, x_bottom, y_top, y_bottom, 0..self.n());
    }

    /// y += A x, exact on the banded rows `rows` and on every border row
    /// (`y_top` elsewhere is left partly summed, for the caller to ignore).
    pub fn mul_add_rows(
        &self,
        x_top: &[f64],
        x_bottom: &[f64],
        y_top: &mut [f64],
        y_bottom: &mut [f64],
        rows: std::ops::Range<usize>,
    ) {
        self.band.mul_add_rows(x_top, y_top, rows);
        self.mul_add_border(x_top, x_bottom, y_top, y_bottom);
    }

    /// y += [0 E; Eᵀ D] x: the border's and the corner's part of a product.
    pub fn mul_add_border(
        &self,
        x_top: &[f64],
        x_bottom: &[f64],
        y_top: &mut [f64],
        y_bottom: &mut [f64],
    ) {
        let (n, m) = (self.n(), self.m());
        let (r0, r1) = (self.border_rows().start, self.border_rows().end);
        let es = self.border.as_slice();
        for c in 0..m {
            let col = &es[c * n + r0..c * n + r1];
            // The axpy and the sum apart: the axpy then runs side by side
            // (crate::simd), the sum keeps its order (the same bits).
            crate::simd::axpy(x_bottom[c], col, &mut y_top[r0..r1]);
            let mut acc = 0.0;
            for (xt, e) in x_top[r0..r1].iter().zip(col) {
                acc += e * xt;
            }
            y_bottom[c] += acc;
            for d in 0..m {
                y_bottom[c] += self.corner[(c, d)] * x_bottom[d];
            }
        }
    }
}

/// The factor of a [`BorderedSpd`]: L, Y = L⁻¹E and the Schur complement's
/// Cholesky factor.
#[derive(Debug, Clone)]
pub struct BorderedCholesky(BorderedSpd);

impl BorderedCholesky {
    /// The factor of `src` on the banded rows `rows`, from this factor of
    /// `src` on its own active rows (a window moved along the rail): L by
    /// [`BandedSpd`]'s row-by-row refactorisation, Y and S formed again
    /// only when a row they rest on changed (Y's rows and the `bw` after
    /// its cut). The same bits as `src` copied onto `rows` and factored.
    /// Returns the factor and the banded rows whose factor is as it was.
    pub fn refactor_moved(
        self,
        src: &BorderedSpd,
        rows: std::ops::Range<usize>,
    ) -> Result<(BorderedCholesky, std::ops::Range<usize>), DynamicsError> {
        let mut a = self.0;
        let (old_fill, had_schur) = (a.fill.clone(), a.schur.is_some());
        let kept = a.band.refactor_moved(&src.band, rows)?;
        let y_kept = had_schur
            && a.m() > 0
            && a.fill_bound().start == old_fill.start
            && kept.start <= old_fill.start
            && old_fill.end + a.band.bw.max(1) <= kept.end;
        if !y_kept {
            a.schur = None;
            a.factor_border()?;
        }
        Ok((BorderedCholesky(a), kept))
    }

    with_fma!(
        /// L⁻¹ b for b = Σ w e_i over `entries` (rows in the band's active
        /// rows), into `out` (its storage reused).
        pub fn forward_sparse / forward_sparse_fma => forward_sparse_body(&self, entries: &[(usize, f64)], out: &mut ForwardColumn));

    #[inline(always)]
    pub(crate) fn forward_sparse_body(&self, entries: &[(usize, f64)], out: &mut ForwardColumn) {
        let band = &self.0.band;
        let active = band.active();
        out.values.clear();
        let Some(load) = SparseLoad::of(entries, &active) else {
            out.start = active.start;
            return;
        };
        if band.fixed() {
            let mut fill = bw4_loaded(band, &load, out);
            while !fill.done {
                bw4_fill_row(band, &mut fill, out);
            }
            return;
        }
        let (b, r0, bw) = (load.b(), load.r0, band.bw);
        out.start = r0;
        let (mut peak, mut small) = (0.0f64, 0usize);
        for i in r0..active.end {
            let bi = b.get(i - r0).copied().unwrap_or(0.0);
            let k0 = i.saturating_sub(bw).max(r0);
            let f = &band.fwd[i * bw + (k0 + bw - i)..(i + 1) * bw];
            let mut y = bi * band.inv_diag[i];
            for (fk, x) in f.iter().zip(&out.values[k0 - r0..]) {
                y = (-fk).mul_add(*x, y);
            }
            out.values.push(y);
            peak = peak.max(y.abs());
            if i >= r0 + b.len() && y.abs() <= POINT_LOAD_CUT * peak {
                small += 1;
                if small == bw.max(1) {
                    out.values.truncate(out.values.len() - small);
                    return;
                }
            } else {
                small = 0;
            }
        }
    }

    with_fma!(
        /// `forward_sparse` of each of `loads` into `outs` (as many; their
        /// storage reused), four columns side by side at half-bandwidth 4:
        /// a column's rows form one dependency chain, so four chains keep
        /// the core busy where one leaves it waiting (the same operations
        /// a column as one at a time, the same bits).
        pub fn forward_sparse_all / forward_sparse_all_fma => forward_sparse_all_body(&self, loads: &[&[(usize, f64)]], outs: &mut [ForwardColumn]));

    #[inline(always)]
    pub(crate) fn forward_sparse_all_body(
        &self,
        loads: &[&[(usize, f64)]],
        outs: &mut [ForwardColumn],
    ) {
        assert_eq!(loads.len(), outs.len(), "a column for each load");
        let band = &self.0.band;
        let active = band.active();
        let mut at = 0;
        if band.fixed() {
            while at + 4 <= loads.len() {
                let group: [Option<SparseLoad>; 4] =
                    std::array::from_fn(|k| SparseLoad::of(loads[at + k], &active));
                let [Some(l0), Some(l1), Some(l2), Some(l3)] = group else {
                    break;
                };
                let sl = [l0, l1, l2, l3];
                let group = &mut outs[at..at + 4];
                let mut fills: [Fill; 4] =
                    std::array::from_fn(|k| bw4_loaded(band, &sl[k], &mut group[k]));
                loop {
                    let mut busy = false;
                    for (fill, out) in fills.iter_mut().zip(group.iter_mut()) {
                        if !fill.done {
                            bw4_fill_row(band, fill, out);
                            busy = true;
                        }
                    }
                    if !busy {
                        break;
                    }
                }
                at += 4;
            }
        }
        for (entries, out) in loads[at..].iter().zip(&mut outs[at..]) {
            self.forward_sparse_body(entries, out);
        }
    }

    /// p = Yᵀ y: the border's part of a forward-substituted column (m
    /// entries, into `out`).
    pub fn border_dots(&self, y: &ForwardColumn, out: &mut [f64]) {
        let b = &self.0;
        let n = b.n();
        let (lo, hi) = (
            y.start.max(b.fill.start),
            (y.start + y.values.len()).min(b.fill.end),
        );
        let ys = b.y.as_slice();
        for (c, o) in out.iter_mut().enumerate() {
            *o = if lo < hi {
                ys[c * n + lo..c * n + hi]
                    .iter()
                    .zip(&y.values[lo - y.start..hi - y.start])
                    .map(|(a, v)| a * v)
                    .sum()
            } else {
                0.0
            };
        }
    }

    /// g ← S⁻¹ g with the Schur complement (m entries; nothing without a border).
    pub fn schur_solve_in_place(&self, g: &mut [f64]) {
        if let Some(s) = &self.0.schur {
            s.solve_mut(&mut nalgebra::DVectorViewMut::from_slice(g, g.len()));
        }
    }

    /// L⁻¹ top in place (zero outside the band's active rows): a solve's
    /// first half.
    pub fn forward_in_place(&self, top: &mut [f64]) {
        let band = &self.0.band;
        band.zero_inactive(top);
        band.forward_in_place(top, band.active().start);
    }

    /// L⁻¹ top in place on the active rows only: entries outside them are
    /// neither read nor written.
    pub fn forward_active_in_place(&self, top: &mut [f64]) {
        let band = &self.0.band;
        band.forward_in_place(top, band.active().start);
    }

    /// The modal part of the answer, S⁻¹(bottom − Yᵀ top), for a `top`
    /// that holds L⁻¹ of the right-hand side's top (into `bottom`).
    pub fn border_answer(&self, top: &[f64], bottom: &mut [f64]) {
        self.0.border_answer(top, bottom);
    }

    /// Finish a solve whose forward substitution is done: `top` holds L⁻¹
    /// of the right-hand side's top (zero outside the active rows, e.g. a
    /// sum of [`ForwardColumn`]s), `bottom` its bottom; both become x.
    pub fn solve_after_forward(&self, top: &mut [f64], bottom: &mut [f64]) {
        self.0.solve_after_forward(top, bottom);
    }

    /// As `solve_after_forward` for a right-hand side whose answer's modal
    /// part `modes` is known already (e.g. from a contact basis): only the
    /// banded part is finished, in `top`.
    pub fn solve_with_modes(&self, top: &mut [f64], modes: &[f64]) {
        self.0.solve_with_modes(top, modes);
    }

    /// Solve in place on the active rows only: entries of `top` outside
    /// them are neither read nor written (a caller that reads only the
    /// active rows need not zero the rest).
    pub fn solve_active_in_place(&self, top: &mut [f64], bottom: &mut [f64]) {
        self.0
            .band
            .forward_in_place(top, self.0.band.active().start);
        self.0.solve_after_forward(top, bottom);
    }

    /// Solve in place: `top` has n entries, `bottom` m. `top` is zero
    /// outside the active rows.
    pub fn solve_in_place(&self, top: &mut [f64], bottom: &mut [f64]) {
        self.0.solve_factored(top, bottom);
    }

    /// The band's active rows.
    pub fn active(&self) -> std::ops::Range<usize> {
        self.0.band.active()
    }

    /// L's entry (i, j), j ≤ i, of the band.
    pub fn band_get(&self, i: usize, j: usize) -> f64 {
        self.0.band.get(i, j)
    }

    pub fn n(&self) -> usize {
        self.0.n()
    }

    pub fn m(&self) -> usize {
        self.0.m()
    }

    /// The storage back, to be refilled (`copy_active_from`) and factored
    /// again: a step's matrix reuses the last step's allocation.
    pub fn into_storage(self) -> BorderedSpd {
        self.0
    }
}

#[cfg(test)]
mod fma_tests {
    use super::*;

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    /// What `factor`, the substitutions and `forward_sparse` run on this
    /// machine (compiled with FMA where the CPU has it) and their portable
    /// bodies (the C library's fma, as on a machine without it) give the
    /// same bits: a run's bits do not depend on the CPU.
    #[test]
    fn the_fma_kernels_give_the_portable_kernels_bits() {
        let n = 200;
        for generic in [false, true] {
            let mut a = crate::tests::track_like_band(n, 60..90, 3);
            a.band.force_generic_kernels(generic);
            a.band.set_active(10, 190);
            let mut portable = a.clone();
            portable.factor_body().unwrap();
            let f = a.factor().unwrap();
            let (p, q) = (&portable, &f.0);
            for (x, y) in [
                (&p.band.data, &q.band.data),
                (&p.band.inv_diag, &q.band.inv_diag),
                (&p.band.inv_pivot, &q.band.inv_pivot),
                (&p.band.fwd, &q.band.fwd),
                (&p.band.bwd, &q.band.bwd),
            ] {
                assert_eq!(bits(x), bits(y), "factor, generic kernels {generic}");
            }
            assert_eq!(bits(p.y.as_slice()), bits(q.y.as_slice()), "Y = L⁻¹E");
            let rhs: Vec<f64> = (0..n).map(|i| (0.3 * i as f64).cos()).collect();
            let (mut x1, mut x2) = (rhs.clone(), rhs.clone());
            q.band.forward_in_place(&mut x1, 10);
            q.band.forward_body(&mut x2, 10);
            assert_eq!(bits(&x1), bits(&x2), "forward, generic kernels {generic}");
            q.band.backward_in_place(&mut x1);
            q.band.backward_body(&mut x2);
            assert_eq!(bits(&x1), bits(&x2), "backward, generic kernels {generic}");
            let entries = [(70, 0.7), (71, -0.2), (73, 1.1)];
            let (mut c1, mut c2) = (ForwardColumn::default(), ForwardColumn::default());
            f.forward_sparse(&entries, &mut c1);
            f.forward_sparse_body(&entries, &mut c2);
            assert!(c1.values.len() > 20);
            assert_eq!((c1.start, bits(&c1.values)), (c2.start, bits(&c2.values)));
        }
    }

    /// Four columns side by side give each column's bits of one at a time
    /// (nine loads: two groups of four and one left, one reaching the
    /// active rows' end, one of a single weight), on either kernel, with
    /// FMA or portable.
    #[test]
    fn columns_side_by_side_are_the_columns_one_at_a_time() {
        let n = 200;
        for generic in [false, true] {
            let mut a = crate::tests::track_like_band(n, 60..90, 3);
            a.band.force_generic_kernels(generic);
            a.band.set_active(10, 190);
            let f = a.factor().unwrap();
            let loads: Vec<Vec<(usize, f64)>> = (0..9)
                .map(|k| match k {
                    3 => vec![(186, 0.4), (188, -0.9)],
                    5 => vec![(40, 1.0)],
                    _ => vec![(12 + 17 * k, 0.7), (13 + 17 * k, -0.2), (15 + 17 * k, 1.1)],
                })
                .collect();
            let refs: Vec<&[(usize, f64)]> = loads.iter().map(|l| l.as_slice()).collect();
            // Stale storage in the outputs: each is overwritten.
            let stale = ForwardColumn {
                start: 3,
                values: vec![9.0; 300],
            };
            let (mut all, mut portable) = (vec![stale.clone(); 9], vec![stale; 9]);
            f.forward_sparse_all(&refs, &mut all);
            f.forward_sparse_all_body(&refs, &mut portable);
            for (k, entries) in refs.iter().enumerate() {
                let mut one = ForwardColumn::default();
                f.forward_sparse(entries, &mut one);
                assert!(!one.values.is_empty(), "load {k}");
                for (what, got) in [("fma", &all[k]), ("portable", &portable[k])] {
                    assert_eq!(
                        (got.start, bits(&got.values)),
                        (one.start, bits(&one.values)),
                        "load {k}, {what}, generic kernels {generic}"
                    );
                }
            }
        }
    }
}
