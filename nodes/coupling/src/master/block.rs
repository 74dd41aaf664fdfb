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

    /// Σ over the lags `lags` (cut at the block's) and its wheelsets c
    /// (leaving out column `skip`) of `term(H_l[r][c], actual, assumed)`
    /// with the block's entries of the rows `actual(at − l)` and
    /// `assumed[at − l]` (in the master's numbering). The rows are taken once
    /// a lag, not an entry at a time (the same sums in the same order).
    #[allow(clippy::too_many_arguments)]
    fn sum_lags<'a>(
        &self,
        r: usize,
        at: usize,
        lags: std::ops::RangeInclusive<usize>,
        skip: Option<usize>,
        actual: impl Fn(usize) -> &'a [f64],
        assumed: &[Vec<f64>],
        term: impl Fn(f64, f64, f64) -> f64,
    ) -> f64 {
        let (w, j0) = (self.wheels, self.first);
        let mut sum = 0.0;
        let last = (*lags.end()).min(self.lags.saturating_sub(1));
        for l in *lags.start()..=last {
            let h = &self.h[l * w * w + r * w..][..w];
            let a = &actual(at - l)[j0..j0 + w];
            let s = &assumed[at - l][j0..j0 + w];
            for c in (0..w).filter(|&c| Some(c) != skip) {
                sum += term(h[c], a[c], s[c]);
            }
        }
        sum
    }

    /// What the response says wheelset r of the block moves at step index
    /// `at` of a trajectory: Σ H_l[r][c]·(actual(at − l)[j] − assumed[at − l][j])
    /// over the lags `lags` (cut at the block's) and its wheelsets c (j in
    /// the master's numbering), leaving out column `skip` (m).
    pub(super) fn shift<'a>(
        &self,
        r: usize,
        at: usize,
        lags: std::ops::RangeInclusive<usize>,
        skip: Option<usize>,
        actual: impl Fn(usize) -> &'a [f64],
        assumed: &[Vec<f64>],
    ) -> f64 {
        self.sum_lags(r, at, lags, skip, actual, assumed, |h, a, s| h * (a - s))
    }

    /// The size of what [`Block::shift`] sums over the lags 0..=`at`: Σ
    /// |H_l[r][c]|·(|actual| + |assumed|) (m). Both sides of the exactness
    /// check round relative to it, not to the wheel's own displacement: the
    /// vehicle integrates the full forces, and the sum cancels terms of this
    /// size down to a displacement that passes through zero.
    pub(super) fn shift_magnitude<'a>(
        &self,
        r: usize,
        at: usize,
        actual: impl Fn(usize) -> &'a [f64],
        assumed: &[Vec<f64>],
    ) -> f64 {
        self.sum_lags(r, at, 0..=at, None, actual, assumed, |h, a, s| {
            h.abs() * (a.abs() + s.abs())
        })
    }
}
