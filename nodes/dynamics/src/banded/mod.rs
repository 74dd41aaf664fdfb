//! Banded SPD Cholesky, and a bordered variant for "banded track + a few
//! dense bridge modes".
//!
//! Why by hand: nalgebra has dense and general sparse (CSC) Cholesky but no
//! band storage. A rail on discrete supports gives a matrix of a few thousand
//! rows with half-bandwidth ~5, refactorised every time step; band storage
//! makes that O(n·b²) with no symbolic phase. The tests check it against
//! nalgebra's dense Cholesky.

use crate::DynamicsError;
use nalgebra::DMatrix;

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
        self.factor_range(self.lo..self.hi)
    }

    /// Rows `rows` of the factorisation (the rows before them done), by the
    /// kernels a whole factorisation uses for them.
    #[inline(always)]
    fn factor_range(&mut self, rows: std::ops::Range<usize>) -> Result<(), DynamicsError> {
        if self.fixed() {
            let split = (self.lo + TRACK_BW).clamp(rows.start, rows.end.max(rows.start));
            self.factor_rows(rows.start..split)?;
            self.factor_fixed::<TRACK_BW>(split..rows.end)
        } else {
            self.factor_rows(rows)
        }
    }

    with_fma!(
        /// The factor of `src` on the rows `rows`, in this storage, which
        /// holds the factor of `src` on its own active rows (a window moved
        /// along the rail). Rows are factored from the new first row until
        /// `bw` in a row come out bit for bit as they were: every later row
        /// reads only those rows and `src`'s, so it is as it was too, up to
        /// the old last row; from there on the rows are factored. The same
        /// bits as `src` copied onto `rows` and factored, by construction.
        /// A window that moved back is factored whole. Returns the rows kept
        /// as they were (empty when none were).
        pub(crate) fn refactor_moved / refactor_moved_fma => refactor_moved_body(&mut self, src: &BandedSpd, rows: std::ops::Range<usize>) -> Result<std::ops::Range<usize>, DynamicsError>);

    #[inline(always)]
    pub(crate) fn refactor_moved_body(
        &mut self,
        src: &BandedSpd,
        rows: std::ops::Range<usize>,
    ) -> Result<std::ops::Range<usize>, DynamicsError> {
        assert_eq!(
            (self.n, self.bw),
            (src.n, src.bw),
            "refactor of another shape"
        );
        let (bw, w) = (self.bw, self.bw + 1);
        let (old_lo, old_hi) = (self.lo, self.hi);
        let factored = self.inv_diag.len() == self.n;
        self.set_active(rows.start, rows.end);
        let copy = |me: &mut BandedSpd, r: std::ops::Range<usize>| {
            me.data[r.start * w..r.end * w].copy_from_slice(&src.data[r.start * w..r.end * w]);
        };
        if !factored || rows.start < old_lo || rows.start >= old_hi {
            copy(self, rows.clone());
            self.factor_body()?;
            return Ok(rows.end..rows.end);
        }
        let limit = old_hi.min(rows.end);
        let (mut i, mut same) = (rows.start, 0);
        // A row's state on the stack at the track's half-bandwidth.
        let (mut on_stack, mut on_heap) = ([0.0f64; 5 + 2 + 2 * TRACK_BW], Vec::new());
        let was = scratch(&mut on_stack, &mut on_heap, w + 2 + 2 * bw);
        while i < limit && same < bw.max(1) {
            self.row_state(i, was);
            copy(self, i..i + 1);
            self.factor_range(i..i + 1)?;
            same = if self.row_is(i, was) { same + 1 } else { 0 };
            i += 1;
        }
        let kept = if same >= bw.max(1) {
            i..limit
        } else {
            limit..limit
        };
        copy(self, limit..rows.end);
        self.factor_range(limit..rows.end)?;
        Ok(kept)
    }

    /// Row i's factor: L's row, 1/L(i,i), 1/d_i and the substitutions'
    /// rows (all a later row or a solve reads of it), into `out`.
    fn row_state(&self, i: usize, out: &mut [f64]) {
        let (bw, w) = (self.bw, self.bw + 1);
        out[..w].copy_from_slice(&self.data[i * w..(i + 1) * w]);
        out[w] = self.inv_diag[i];
        out[w + 1] = self.inv_pivot[i];
        out[w + 2..w + 2 + bw].copy_from_slice(&self.fwd[i * bw..(i + 1) * bw]);
        out[w + 2 + bw..].copy_from_slice(&self.bwd[i * bw..(i + 1) * bw]);
    }

    /// Row i's factor is `was`, bit for bit.
    fn row_is(&self, i: usize, was: &[f64]) -> bool {
        let (bw, w) = (self.bw, self.bw + 1);
        let now = self.data[i * w..(i + 1) * w]
            .iter()
            .chain([&self.inv_diag[i], &self.inv_pivot[i]])
            .chain(&self.fwd[i * bw..(i + 1) * bw])
            .chain(&self.bwd[i * bw..(i + 1) * bw]);
        now.zip(was).all(|(a, b)| a.to_bits() == b.to_bits())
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
        let (mut on_stack, mut on_heap) = ([0.0f64; 8], Vec::new());
        let srow = scratch(&mut on_stack, &mut on_heap, bw);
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
        // The rows' slices zipped (no bounds check a row).
        let rows = self.fwd[split * 4..self.hi * 4]
            .chunks_exact(4)
            .zip(&self.inv_diag[split..self.hi])
            .zip(&mut b[split..self.hi]);
        for ((f, inv), bi) in rows {
            // Only the last multiply-add waits for the row before.
            let t = (-f[2]).mul_add(q2, (-f[1]).mul_add(q1, (-f[0]).mul_add(q0, *bi * inv)));
            let y = (-f[3]).mul_add(q3, t);
            *bi = y;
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
            // Bounds stated once, so that the loop checks none a row.
            assert!(hi <= b.len() && hi <= self.inv_diag.len() && hi * B <= self.bwd.len());
            assert!(split >= B);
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

/// `len` zeros in `stack` when it is long enough (no allocation), else in
/// `heap`.
fn scratch<'a>(stack: &'a mut [f64], heap: &'a mut Vec<f64>, len: usize) -> &'a mut [f64] {
    if len <= stack.len() {
        &mut stack[..len]
    } else {
        heap.resize(len, 0.0);
        heap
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

mod bordered;
mod point_load;
mod product;
pub use bordered::{BorderedCholesky, BorderedSpd};
pub use point_load::{ForwardColumn, SparseRows};
pub use product::BandRows;
