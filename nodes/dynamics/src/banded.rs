//! Banded SPD Cholesky, and a bordered variant for "banded track + a few
//! dense bridge modes".
//!
//! Why by hand: nalgebra has dense and general sparse (CSC) Cholesky but no
//! band storage. A rail on discrete supports gives a matrix of a few thousand
//! rows with half-bandwidth ~5, refactorised every time step; band storage
//! makes that O(n·b²) with no symbolic phase. The tests check it against
//! nalgebra's dense Cholesky.

use crate::DynamicsError;
use nalgebra::{DMatrix, DVector};

/// A point load's forward substitution is cut where it has decayed below
/// this fraction of its peak (rows past it would change a product with it
/// by less than 1e-20 relative: far below round-off).
const POINT_LOAD_CUT: f64 = 1e-20;

/// Half-bandwidth of the track's matrices (a rail element's (w, ψ) of two
/// nodes with a sleeper between): its kernels have a fixed-size version.
const TRACK_BW: usize = 4;

/// `$vis fn $name(args) -> R` that runs `$body(args)` compiled with the
/// fused multiply-add where the CPU has it. The substitution and
/// factorisation chains are `mul_add` (one rounding): one instruction with
/// FMA (a chain link of one latency instead of a multiply's and a
/// subtraction's), else the C library's `fma`, which rounds the same, so
/// every machine gives the same bits.
macro_rules! with_fma {
    ($(#[$m:meta])* $vis:vis fn $name:ident / $fast:ident => $body:ident
     (&mut $s:tt $(, $arg:ident : $ty:ty)* $(,)?) $(-> $ret:ty)?) => {
        with_fma!(@ [$(#[$m])*] [&mut $s] $s $vis $name $fast $body ($($arg: $ty),*) ($($ret)?));
    };
    ($(#[$m:meta])* $vis:vis fn $name:ident / $fast:ident => $body:ident
     (& $s:tt $(, $arg:ident : $ty:ty)* $(,)?) $(-> $ret:ty)?) => {
        with_fma!(@ [$(#[$m])*] [& $s] $s $vis $name $fast $body ($($arg: $ty),*) ($($ret)?));
    };
    (@ [$($doc:tt)*] [$($recv:tt)*] $s:tt $vis:vis $name:ident $fast:ident $body:ident
     ($($arg:ident : $ty:ty),*) ($($ret:ty)?)) => {
        $($doc)*
        $vis fn $name($($recv)* $(, $arg: $ty)*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            if std::is_x86_feature_detected!("fma") {
                // SAFETY: the CPU has the feature `$fast` is compiled for.
                return unsafe { $s.$fast($($arg),*) };
            }
            $s.$body($($arg),*)
        }
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "fma")]
        fn $fast($($recv)* $(, $arg: $ty)*) $(-> $ret)? {
            $s.$body($($arg),*)
        }
    };
}

/// Symmetric positive-definite matrix in lower band storage:
/// entry (i, j) with i − bw ≤ j ≤ i at `data[i * (bw + 1) + (j + bw − i)]`.
/// [`BandedSpd::factor`] consumes it and gives a [`BandedCholesky`]: only a
/// factor can be solved with.
#[derive(Debug, Clone, PartialEq)]
pub struct BandedSpd {
    n: usize,
    bw: usize,
    data: Vec<f64>,
    /// Use the general kernels even at the track's half-bandwidth (to check
    /// that the fixed-size ones give the same bits).
    generic: bool,
    /// 1/L(i,i) after factorisation: substitutions multiply instead of divide.
    inv_diag: Vec<f64>,
    /// 1/L(i,i)² = 1/d_i, d_i = A(i,i) − Σ_j s_ij²/d_j (s_ij: L(i,j) before
    /// its scaling by 1/L(j,j)): the factorisation's row-to-row chain is then
    /// one division, not a square root and a division (docs/performance.md).
    inv_pivot: Vec<f64>,
    /// After factorisation, row i's L(i, i−bw+k)/L(i,i) (forward) and
    /// L(i, i−bw+k)/L(j,j), j = i−bw+k (backward): a substitution's
    /// row-to-row dependency is then one product and one difference.
    fwd: Vec<f64>,
    bwd: Vec<f64>,
    /// Rows `lo..hi` are active: `factor` and the solves work on that
    /// principal submatrix, and a solve returns zero outside it.
    lo: usize,
    hi: usize,
}

impl BandedSpd {
    pub fn zeros(n: usize, half_bandwidth: usize) -> Self {
        BandedSpd {
            n,
            bw: half_bandwidth,
            data: vec![0.0; n * (half_bandwidth + 1)],
            generic: false,
            inv_diag: Vec::new(),
            inv_pivot: Vec::new(),
            fwd: Vec::new(),
            bwd: Vec::new(),
            lo: 0,
            hi: n,
        }
    }

    /// Restrict `factor` and the solves to rows `lo..hi` (all rows by
    /// default): the rest are held fixed by the caller.
    pub fn set_active(&mut self, lo: usize, hi: usize) {
        assert!(
            lo <= hi && hi <= self.n,
            "active rows {lo}..{hi} outside 0..{}",
            self.n
        );
        self.lo = lo;
        self.hi = hi;
    }

    /// Use the general kernels at every half-bandwidth (the fixed-size
    /// half-bandwidth-4 kernels are meant to give the same bits: a test
    /// checks it with this).
    pub fn force_generic_kernels(&mut self, on: bool) {
        self.generic = on;
    }

    /// The fixed-size kernels apply.
    fn fixed(&self) -> bool {
        self.bw == TRACK_BW && !self.generic
    }

    /// The active rows.
    pub fn active(&self) -> std::ops::Range<usize> {
        self.lo..self.hi
    }

    /// Zero `b` outside the active rows (where a solve's answer is zero).
    pub fn zero_inactive(&self, b: &mut [f64]) {
        b[..self.lo].iter_mut().for_each(|x| *x = 0.0);
        b[self.hi..].iter_mut().for_each(|x| *x = 0.0);
    }

    pub fn n(&self) -> usize {
        self.n
    }

    pub fn half_bandwidth(&self) -> usize {
        self.bw
    }

    #[inline]
    fn idx(&self, i: usize, j: usize) -> usize {
        debug_assert!(
            j <= i && i - j <= self.bw,
            "({i},{j}) outside band {}",
            self.bw
        );
        i * (self.bw + 1) + (j + self.bw - i)
    }

    /// Add `v` to entries (i, j) and (j, i).
    #[inline]
    pub fn add(&mut self, i: usize, j: usize, v: f64) {
        let (i, j) = if i >= j { (i, j) } else { (j, i) };
        let k = self.idx(i, j);
        self.data[k] += v;
    }

    pub fn get(&self, i: usize, j: usize) -> f64 {
        let (i, j) = if i >= j { (i, j) } else { (j, i) };
        if i - j > self.bw {
            0.0
        } else {
            self.data[self.idx(i, j)]
        }
    }

    /// y += A x (before factorisation).
    pub fn mul_add(&self, x: &[f64], y: &mut [f64]) {
        self.mul_add_rows(x, y, 0..self.n);
    }

    /// y += A x on the rows `rows` (before factorisation); y outside them is
    /// left partly summed, for the caller to ignore.
    pub fn mul_add_rows(&self, x: &[f64], y: &mut [f64], rows: std::ops::Range<usize>) {
        // Row r's upper part is stored in rows r+1..=r+bw.
        let end = (rows.end + self.bw).min(self.n);
        if self.fixed() {
            return self.mul_add_bw4(x, y, rows.start..end);
        }
        self.mul_add_generic(x, y, rows.start..end);
    }

    fn mul_add_generic(&self, x: &[f64], y: &mut [f64], rows: std::ops::Range<usize>) {
        let bw = self.bw;
        let w = bw + 1;
        for i in rows {
            let j0 = i.saturating_sub(bw);
            let row = &self.data[i * w + (j0 + bw - i)..i * w + bw];
            let xi = x[i];
            let mut s = self.data[i * w + bw] * xi;
            for ((yj, xj), a) in y[j0..i].iter_mut().zip(&x[j0..i]).zip(row) {
                s += a * xj;
                *yj += a * xi;
            }
            y[i] += s;
        }
    }

    /// The same for half-bandwidth 4: the four entries of y still being
    /// summed ride in named registers (an array here is spilled to the stack
    /// and shifted through memory); same operations, same order.
    fn mul_add_bw4(&self, x: &[f64], y: &mut [f64], rows: std::ops::Range<usize>) {
        let split = rows.start.max(4).min(rows.end);
        self.mul_add_generic(x, y, rows.start..split);
        if split == rows.end {
            return;
        }
        let (mut y0, mut y1, mut y2, mut y3) =
            (y[split - 4], y[split - 3], y[split - 2], y[split - 1]);
        for i in split..rows.end {
            let a = &self.data[i * 5..i * 5 + 5];
            let xs = &x[i - 4..=i];
            let xi = xs[4];
            let mut s = a[4] * xi;
            s += a[0] * xs[0];
            y0 += a[0] * xi;
            s += a[1] * xs[1];
            y1 += a[1] * xi;
            s += a[2] * xs[2];
            y2 += a[2] * xi;
            s += a[3] * xs[3];
            y3 += a[3] * xi;
            y[i - 4] = y0;
            (y0, y1, y2, y3) = (y1, y2, y3, y[i] + s);
        }
        y[rows.end - 4..rows.end].copy_from_slice(&[y0, y1, y2, y3]);
    }

    /// Cholesky A = L Lᵀ of the active rows, in this matrix's storage.
    pub fn factor(mut self) -> Result<BandedCholesky, DynamicsError> {
        self.factor_in_place()?;
        Ok(BandedCholesky(self))
    }

    with_fma!(fn factor_in_place / factor_fma => factor_body(&mut self) -> Result<(), DynamicsError>);

    #[inline(always)]
    pub(crate) fn factor_body(&mut self) -> Result<(), DynamicsError> {
        self.inv_diag.resize(self.n, 0.0);
        self.inv_pivot.resize(self.n, 0.0);
        self.fwd.resize(self.n * self.bw, 0.0);
        self.bwd.resize(self.n * self.bw, 0.0);
        let (lo, hi) = (self.lo, self.hi);
        if self.fixed() {
            let split = (lo + TRACK_BW).min(hi);
            self.factor_rows(lo..split)?;
            self.factor_fixed::<TRACK_BW>(split..hi)?;
        } else {
            self.factor_rows(lo..hi)?;
        }
        Ok(())
    }

    /// The same for half-bandwidth B known at compile time, on rows at
    /// least B past the first active row (same operations, same order).
    #[inline(always)]
    fn factor_fixed<const B: usize>(
        &mut self,
        rows: std::ops::Range<usize>,
    ) -> Result<(), DynamicsError> {
        let w = B + 1;
        for i in rows {
            // s: row i of L before its scaling by 1/L(j,j) (s_ij = L(i,j)·L(j,j)).
            let mut s: [f64; B] = self.data[i * w..i * w + B].try_into().expect("B entries");
            let mut d = self.data[i * w + B];
            for jj in 0..B {
                let j = i - B + jj;
                // L(j,k)/L(k,k) for k = i-B+kk sits at index kk - jj + B of
                // row j's `bwd` (written when row j was factored).
                let uj = &self.bwd[j * B..j * B + B];
                let mut sum = s[jj];
                for kk in 0..jj {
                    sum = (-s[kk]).mul_add(uj[kk + B - jj], sum);
                }
                s[jj] = sum;
                d = (-(sum * sum)).mul_add(self.inv_pivot[j], d);
            }
            if d <= 0.0 || !d.is_finite() {
                return Err(DynamicsError::NotPositiveDefinite { index: i, pivot: d });
            }
            // The row's end as factor_rows writes it, written out: a shared
            // helper (with or without the scalings) cost 7-27 % of a 2 700-row
            // factorisation in a side-by-side microbenchmark.
            let rd = 1.0 / d;
            let inv = rd.sqrt();
            self.inv_pivot[i] = rd;
            self.inv_diag[i] = inv;
            self.data[i * w + B] = d.sqrt();
            for jj in 0..B {
                let j = i - B + jj;
                let l = s[jj] * self.inv_diag[j];
                self.data[i * w + jj] = l;
                self.fwd[i * B + jj] = l * inv;
                self.bwd[i * B + jj] = s[jj] * self.inv_pivot[j];
            }
        }
        Ok(())
    }

    /// Rows `rows` of the factorisation, any half-bandwidth. Row i's sums
    /// use its unscaled entries s_ik and the earlier rows' L(j,k)/L(k,k)
    /// (`bwd`): L(i,k)·L(j,k) = s_ik·L(j,k)/L(k,k), so no square root and
    /// one division a row lie on the row-to-row chain. Then
    /// d_i = A(i,i) − Σ_j s_ij²/d_j, 1/L(i,i) = √(1/d_i).
    #[inline(always)]
    fn factor_rows(&mut self, rows: std::ops::Range<usize>) -> Result<(), DynamicsError> {
        let (bw, lo) = (self.bw, self.lo);
        let w = bw + 1;
        let mut srow = vec![0.0f64; bw];
        for i in rows {
            let j0 = i.saturating_sub(bw).max(lo);
            let mut d = self.data[i * w + bw];
            for j in j0..i {
                let k0 = j0.max(j.saturating_sub(bw));
                let mut s = self.data[i * w + (j + bw - i)];
                for k in k0..j {
                    s = (-srow[k + bw - i]).mul_add(self.bwd[j * bw + (k + bw - j)], s);
                }
                srow[j + bw - i] = s;
                d = (-(s * s)).mul_add(self.inv_pivot[j], d);
            }
            if d <= 0.0 || !d.is_finite() {
                return Err(DynamicsError::NotPositiveDefinite { index: i, pivot: d });
            }
            let rd = 1.0 / d;
            let inv = rd.sqrt();
            self.inv_pivot[i] = rd;
            self.inv_diag[i] = inv;
            self.data[i * w + bw] = d.sqrt();
            for j in j0..i {
                let (k, s) = (j + bw - i, srow[j + bw - i]);
                let l = s * self.inv_diag[j];
                self.data[i * w + k] = l;
                self.fwd[i * bw + k] = l * inv;
                self.bwd[i * bw + k] = s * self.inv_pivot[j];
            }
        }
        Ok(())
    }

    /// Solve A x = b in place with the factor in this storage.
    fn solve_factored(&self, b: &mut [f64]) {
        self.zero_inactive(b);
        self.forward_in_place(b, self.lo);
        self.backward_in_place(b);
    }

    with_fma!(
        /// L y = b in place on the active rows, for a b whose entries before
        /// `start` are zero.
        fn forward_in_place / forward_fma => forward_body(&self, b: &mut [f64], start: usize));

    #[inline(always)]
    pub(crate) fn forward_body(&self, b: &mut [f64], start: usize) {
        let start = start.max(self.lo);
        if self.fixed() {
            return self.forward_bw4(b, start);
        }
        self.forward_rows(b, start, start..self.hi);
    }

    /// Forward substitution of the rows `rows` (from `start`).
    /// y_i = b_i/L(i,i) − Σ_k L(i,k)/L(i,i)·y_k, k ascending (every
    /// forward substitution here, in this order).
    #[inline(always)]
    fn forward_rows(&self, b: &mut [f64], start: usize, rows: std::ops::Range<usize>) {
        let bw = self.bw;
        for i in rows {
            let k0 = i.saturating_sub(bw).max(start);
            let f = &self.fwd[i * bw + (k0 + bw - i)..(i + 1) * bw];
            let mut y = b[i] * self.inv_diag[i];
            for (fk, x) in f.iter().zip(&b[k0..i]) {
                y = (-fk).mul_add(*x, y);
            }
            b[i] = y;
        }
    }

    /// The same for half-bandwidth 4: the last four results ride in named
    /// registers, which takes the store-to-load round trip out of the
    /// row-to-row dependency chain (same operations, same order).
    #[inline(always)]
    fn forward_bw4(&self, b: &mut [f64], start: usize) {
        let split = (start + 4).min(self.hi);
        self.forward_rows(b, start, start..split);
        if split == self.hi {
            return;
        }
        let (mut q0, mut q1, mut q2, mut q3) =
            (b[split - 4], b[split - 3], b[split - 2], b[split - 1]);
        for i in split..self.hi {
            let f = &self.fwd[i * 4..i * 4 + 4];
            // Only the last multiply-add waits for the row before.
            let t = (-f[2]).mul_add(
                q2,
                (-f[1]).mul_add(q1, (-f[0]).mul_add(q0, b[i] * self.inv_diag[i])),
            );
            let y = (-f[3]).mul_add(q3, t);
            b[i] = y;
            (q0, q1, q2, q3) = (q1, q2, q3, y);
        }
    }

    with_fma!(
        /// Lᵀ x = y in place on the active rows (column sweep: row i of L is
        /// contiguous).
        fn backward_in_place / backward_fma => backward_body(&self, b: &mut [f64]));

    #[inline(always)]
    pub(crate) fn backward_body(&self, b: &mut [f64]) {
        if self.fixed() {
            return self.backward_fixed::<TRACK_BW>(b);
        }
        for i in self.lo..self.hi {
            b[i] *= self.inv_diag[i];
        }
        self.backward_rows(b, self.lo..self.hi);
    }

    /// The same for half-bandwidth B known at compile time: the B entries
    /// still being updated ride in registers (same operations, same order).
    #[inline(always)]
    fn backward_fixed<const B: usize>(&self, b: &mut [f64]) {
        let (lo, hi) = (self.lo, self.hi);
        let split = (lo + B).min(hi);
        if hi > split {
            // p[k] holds b[i - k]/L(i-k, i-k), partly updated.
            let mut p = [0.0f64; B];
            for (k, pk) in p.iter_mut().enumerate() {
                *pk = b[hi - 1 - k] * self.inv_diag[hi - 1 - k];
            }
            for i in (split..hi).rev() {
                let x = p[0];
                b[i] = x;
                let row: &[f64; B] = self.bwd[i * B..(i + 1) * B].try_into().expect("B entries");
                for k in 0..B - 1 {
                    p[k] = (-row[B - 1 - k]).mul_add(x, p[k + 1]);
                }
                p[B - 1] = (-row[0]).mul_add(x, b[i - B] * self.inv_diag[i - B]);
            }
            for (k, pk) in p.iter().enumerate() {
                b[split - 1 - k] = *pk;
            }
        } else {
            for i in lo..hi {
                b[i] *= self.inv_diag[i];
            }
        }
        self.backward_rows(b, lo..split);
    }

    /// Backward substitution of the rows `rows` (the rows after them done;
    /// b on `rows` already divided by L's diagonal): x_j = b_j/L(j,j) −
    /// Σ_i L(i,j)/L(j,j)·x_i, i descending.
    #[inline(always)]
    fn backward_rows(&self, b: &mut [f64], rows: std::ops::Range<usize>) {
        let bw = self.bw;
        for i in rows.rev() {
            let xi = b[i];
            let k0 = i.saturating_sub(bw).max(self.lo);
            let row = &self.bwd[i * bw + (k0 + bw - i)..(i + 1) * bw];
            for (bk, g) in b[k0..i].iter_mut().zip(row) {
                *bk = (-g).mul_add(xi, *bk);
            }
        }
    }

    pub fn to_dense(&self) -> DMatrix<f64> {
        DMatrix::from_fn(self.n, self.n, |i, j| self.get(i, j))
    }
}

/// The Cholesky factor L of a [`BandedSpd`] (on its active rows).
#[derive(Debug, Clone, PartialEq)]
pub struct BandedCholesky(BandedSpd);

impl BandedCholesky {
    /// Solve A x = b in place on the active rows; x is zero outside them.
    pub fn solve_in_place(&self, b: &mut [f64]) {
        self.0.solve_factored(b);
    }

    /// L y = b in place on the active rows, for a b whose entries before
    /// `start` are zero.
    pub fn forward_in_place(&self, b: &mut [f64], start: usize) {
        self.0.forward_in_place(b, start);
    }

    /// Lᵀ x = y in place on the active rows.
    pub fn backward_in_place(&self, b: &mut [f64]) {
        self.0.backward_in_place(b);
    }

    pub fn active(&self) -> std::ops::Range<usize> {
        self.0.active()
    }

    /// L's entry (i, j), j ≤ i.
    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.0.get(i, j)
    }

    /// The storage back, to be refilled and factored again (its values are
    /// the factor's until then).
    pub fn into_storage(self) -> BandedSpd {
        self.0
    }
}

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
                let col = &ys[c * n + fill.start..c * n + fill.end];
                for (t, a) in top[fill.clone()].iter_mut().zip(col) {
                    *t -= a * zc;
                }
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
            let z = s.solve(&DVector::from_column_slice(bottom));
            bottom.copy_from_slice(z.as_slice());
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
            let mut acc = 0.0;
            let xb = x_bottom[c];
            for ((yt, xt), e) in y_top[r0..r1].iter_mut().zip(&x_top[r0..r1]).zip(col) {
                *yt += e * xb;
                acc += e * xt;
            }
            y_bottom[c] += acc;
            for d in 0..m {
                y_bottom[c] += self.corner[(c, d)] * x_bottom[d];
            }
        }
    }
}

/// A [`BandedSpd`]'s band by rows, its non-zeros only (both triangles), for
/// a product with a band that is mostly zeros: the track's damping (pads
/// and ballast only) has ~1 non-zero a row of the band's 9.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SparseRows {
    /// The rows with non-zeros, ascending, and where their entries start
    /// in `col`/`val` (one more: the end).
    rows: Vec<usize>,
    start: Vec<usize>,
    col: Vec<usize>,
    val: Vec<f64>,
}

impl SparseRows {
    pub fn of(a: &BandedSpd) -> SparseRows {
        let (n, bw) = (a.n(), a.half_bandwidth());
        let mut out = SparseRows::default();
        for i in 0..n {
            let first = out.col.len();
            for j in i.saturating_sub(bw)..(i + bw + 1).min(n) {
                let v = a.get(i, j);
                if v != 0.0 {
                    out.col.push(j);
                    out.val.push(v);
                }
            }
            if out.col.len() > first {
                out.rows.push(i);
                out.start.push(first);
            }
        }
        out.start.push(out.col.len());
        out
    }

    /// y_i += Σ_j A(i, j) x_j (j ascending) for the rows i in `rows`.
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
        let r = self.rows();
        for (o, v) in out[r].iter_mut().zip(&self.values) {
            *o += k * v;
        }
    }
}

/// A point load's right-hand side: its weights on the rows from `r0` (a
/// wheel's span a few rows: no allocation for them).
struct SparseLoad {
    r0: usize,
    near: [f64; 8],
    far: Vec<f64>,
    span: usize,
}

impl SparseLoad {
    /// The load of `entries` (rows in `active`), None without entries.
    fn of(entries: &[(usize, f64)], active: &std::ops::Range<usize>) -> Option<SparseLoad> {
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

    fn b(&self) -> &[f64] {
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
struct Fill {
    q: [f64; 4],
    peak: f64,
    small: usize,
    row: usize,
    done: bool,
}

/// [`BorderedCholesky::forward_sparse`] at half-bandwidth 4, the rows of
/// the right-hand side (the last four values ride in registers; the same
/// operations as the general loop, with exact zeros before the first row).
#[inline(always)]
fn bw4_loaded(band: &BandedSpd, load: &SparseLoad, out: &mut ForwardColumn) -> Fill {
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
fn bw4_fill_row(band: &BandedSpd, s: &mut Fill, out: &mut ForwardColumn) {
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

/// The factor of a [`BorderedSpd`]: L, Y = L⁻¹E and the Schur complement's
/// Cholesky factor.
#[derive(Debug, Clone)]
pub struct BorderedCholesky(BorderedSpd);

impl BorderedCholesky {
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
            let z = s.solve(&DVector::from_column_slice(g));
            g.copy_from_slice(z.as_slice());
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
