//! A vehicle's affine response as the master uses it: one block of
//! coupled wheelsets in the master's numbering, and the lag sums over it.

/// One response block in the master's wheel numbering.
pub(super) struct Block {
    pub(super) first: usize,
    pub(super) wheels: usize,
    pub(super) lags: usize,
    /// As `ResponseBlock::compliance_m_per_n`.
    pub(super) h: Vec<f64>,
}

impl Block {
    pub(super) fn h(&self, lag: usize, r: usize, c: usize) -> f64 {
        let w = self.wheels;
        self.h[lag * w * w + r * w + c]
    }

    /// For every wheelset r of the block, into `out[r]`: Σ over the lags
    /// `lags` (cut at the block's) and its wheelsets c (leaving out c = r
    /// with `skip_own`) of H_l[r][c]·d_l[c], d_l = `per_lag` of the block's
    /// entries of the rows `actual(at − l)` and `assumed[at − l]` (in the
    /// master's numbering). d_l is formed once a lag for all r; each r's
    /// sum runs over the lags and the c in order, as one wheelset at a time
    /// would (the same bits).
    #[allow(clippy::too_many_arguments)]
    fn sum_lags<'a>(
        &self,
        at: usize,
        lags: std::ops::RangeInclusive<usize>,
        skip_own: bool,
        actual: impl Fn(usize) -> &'a [f64],
        assumed: &[Vec<f64>],
        per_lag: impl Fn(f64, f64) -> f64,
        h_of: impl Fn(f64) -> f64,
        out: &mut [f64],
    ) {
        let (w, j0) = (self.wheels, self.first);
        let out = &mut out[..w];
        out.iter_mut().for_each(|x| *x = 0.0);
        // A block's few wheelsets on the stack (no allocation a call).
        let (mut on_stack, mut on_heap) = ([0.0f64; 8], Vec::new());
        let d: &mut [f64] = if w <= on_stack.len() {
            &mut on_stack[..w]
        } else {
            on_heap.resize(w, 0.0);
            &mut on_heap
        };
        let last = (*lags.end()).min(self.lags.saturating_sub(1));
        for l in *lags.start()..=last {
            let a = &actual(at - l)[j0..j0 + w];
            let s = &assumed[at - l][j0..j0 + w];
            for ((d, a), s) in d.iter_mut().zip(a).zip(s) {
                *d = per_lag(*a, *s);
            }
            for (r, sum) in out.iter_mut().enumerate() {
                let h = &self.h[l * w * w + r * w..][..w];
                for c in 0..w {
                    if !(skip_own && c == r) {
                        *sum += h_of(h[c]) * d[c];
                    }
                }
            }
        }
    }

    /// What the response says each wheelset r of the block moves at step
    /// index `at` of a trajectory, into `out[r]`: Σ H_l[r][c]·(actual(at −
    /// l)[j] − assumed[at − l][j]) over the lags `lags` (cut at the
    /// block's) and its wheelsets c (j in the master's numbering), leaving
    /// out c = r with `skip_own` (m).
    pub(super) fn shifts<'a>(
        &self,
        at: usize,
        lags: std::ops::RangeInclusive<usize>,
        skip_own: bool,
        actual: impl Fn(usize) -> &'a [f64],
        assumed: &[Vec<f64>],
        out: &mut [f64],
    ) {
        self.sum_lags(
            at,
            lags,
            skip_own,
            actual,
            assumed,
            |a, s| a - s,
            |h| h,
            out,
        )
    }

    /// The size of what [`Block::shifts`] sums over the lags 0..=`at`: Σ
    /// |H_l[r][c]|·(|actual| + |assumed|) (m). Both sides of the exactness
    /// check round relative to it, not to the wheel's own displacement: the
    /// vehicle integrates the full forces, and the sum cancels terms of this
    /// size down to a displacement that passes through zero.
    pub(super) fn shift_magnitudes<'a>(
        &self,
        at: usize,
        actual: impl Fn(usize) -> &'a [f64],
        assumed: &[Vec<f64>],
        out: &mut [f64],
    ) {
        self.sum_lags(
            at,
            0..=at,
            false,
            actual,
            assumed,
            |a, s| a.abs() + s.abs(),
            f64::abs,
            out,
        )
    }
}
