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

    /// Σ over the lags `lags` (cut at the block's) and its wheelsets c (j
    /// in the master's numbering, leaving out column `skip`) of
    /// `term(H_l[r][c], at − l, j)`.
    fn sum_lags(
        &self,
        r: usize,
        at: usize,
        lags: std::ops::RangeInclusive<usize>,
        skip: Option<usize>,
        term: impl Fn(f64, usize, usize) -> f64,
    ) -> f64 {
        let mut sum = 0.0;
        let last = (*lags.end()).min(self.lags.saturating_sub(1));
        for l in *lags.start()..=last {
            for c in (0..self.wheels).filter(|&c| Some(c) != skip) {
                sum += term(self.h(l, r, c), at - l, self.first + c);
            }
        }
        sum
    }

    /// What the response says wheelset r of the block moves at step index
    /// `at` of a trajectory: Σ H_l[r][c]·(actual(at − l, j) − assumed[at − l][j])
    /// over the lags `lags` (cut at the block's) and its wheelsets c (j in
    /// the master's numbering), leaving out column `skip` (m).
    pub(super) fn shift(
        &self,
        r: usize,
        at: usize,
        lags: std::ops::RangeInclusive<usize>,
        skip: Option<usize>,
        actual: impl Fn(usize, usize) -> f64,
        assumed: &[Vec<f64>],
    ) -> f64 {
        self.sum_lags(r, at, lags, skip, |h, m, j| {
            h * (actual(m, j) - assumed[m][j])
        })
    }

    /// The size of what [`Block::shift`] sums over the lags 0..=`at`: Σ
    /// |H_l[r][c]|·(|actual| + |assumed|) (m). Both sides of the exactness
    /// check round relative to it, not to the wheel's own displacement: the
    /// vehicle integrates the full forces, and the sum cancels terms of this
    /// size down to a displacement that passes through zero.
    pub(super) fn shift_magnitude(
        &self,
        r: usize,
        at: usize,
        actual: impl Fn(usize, usize) -> f64,
        assumed: &[Vec<f64>],
    ) -> f64 {
        self.sum_lags(r, at, 0..=at, None, |h, m, j| {
            h.abs() * (actual(m, j).abs() + assumed[m][j].abs())
        })
    }
}
