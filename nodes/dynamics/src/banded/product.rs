//! A constant band's product y += A x by rows, side by side: the track's
//! mass matrix in every step's right-hand side.

use super::*;

/// A [`BandedSpd`] of half-bandwidth 4 (the track's) laid out by diagonal
/// for y += A x: each row's sum is a fixed expression of its nine entries,
///
///   y_j ← ((((y_j + s_j) + A(j+1,j)x_{j+1}) + A(j+2,j)x_{j+2})
///          + A(j+3,j)x_{j+3}) + A(j+4,j)x_{j+4},
///   s_j = A(j,j)x_j + A(j,j−4)x_{j−4} + … + A(j,j−1)x_{j−1} (left to right),
///
/// the same operations in the same order as [`BandedSpd::mul_add_rows`],
/// which carries the upper sums from row to row in registers. Here the rows
/// are independent, so four go side by side in AVX lanes (the same bits;
/// a quarter of the instructions of the mass product, issue 30).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BandRows {
    n: usize,
    /// diag[k][j] = A(j, j − 4 + k): k = 4 the diagonal.
    diag: [Vec<f64>; 5],
}

impl BandRows {
    /// `a`'s band by diagonals; None unless its half-bandwidth is 4.
    pub fn of(a: &BandedSpd) -> Option<BandRows> {
        if a.half_bandwidth() != TRACK_BW {
            return None;
        }
        let n = a.n();
        let diag = std::array::from_fn(|k| (0..n).map(|j| a.data[j * 5 + k]).collect());
        Some(BandRows { n, diag })
    }

    /// y_j = Σ_i A(j, i) x_i for the rows j in `rows`, summed onto 0.0 as
    /// [`BandRows::mul_add_rows`] sums onto y_j (the bits of a zeroed y and
    /// that, without the zeroing pass); y elsewhere untouched.
    pub fn assign_rows(&self, x: &[f64], y: &mut [f64], rows: std::ops::Range<usize>) {
        self.rows::<false>(x, y, rows);
    }

    /// y_j += Σ_i A(j, i) x_i for the rows j in `rows`, exactly as
    /// [`BandedSpd::mul_add_rows`] sums them; y elsewhere untouched.
    pub fn mul_add_rows(&self, x: &[f64], y: &mut [f64], rows: std::ops::Range<usize>) {
        self.rows::<true>(x, y, rows);
    }

    /// The rows' sums onto y_j (`ADD`) or onto 0.0.
    fn rows<const ADD: bool>(&self, x: &[f64], y: &mut [f64], rows: std::ops::Range<usize>) {
        let n = self.n;
        assert!(
            rows.end <= n && x.len() >= n && y.len() >= n,
            "rows within the band"
        );
        // Rows with all nine entries side by side; the few at the ends
        // (missing entries left out, as the row-carrying loop has them) one
        // by one.
        let lo = rows.start.max(4).min(rows.end);
        let hi = rows.end.min(n.saturating_sub(4)).max(lo);
        for j in (rows.start..lo).chain(hi..rows.end) {
            y[j] = self.row(x, if ADD { y[j] } else { 0.0 }, j);
        }
        self.inner_rows::<ADD>(x, y, lo..hi);
    }

    /// Row j's sum on y_j = `y` (any j).
    fn row(&self, x: &[f64], y: f64, j: usize) -> f64 {
        let d = &self.diag;
        let mut s = d[4][j] * x[j];
        for i in j.saturating_sub(4)..j {
            s += d[i + 4 - j][j] * x[i];
        }
        let mut y = y + s;
        for i in j + 1..(j + 5).min(self.n) {
            y += d[j + 4 - i][i] * x[i];
        }
        y
    }

    /// `inner_rows_body` compiled with AVX where the CPU has it.
    fn inner_rows<const ADD: bool>(&self, x: &[f64], y: &mut [f64], rows: std::ops::Range<usize>) {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx") {
            // SAFETY: the CPU has the feature `inner_rows_avx` is compiled for.
            return unsafe { self.inner_rows_avx::<ADD>(x, y, rows) };
        }
        self.inner_rows_body::<ADD>(x, y, rows)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    fn inner_rows_avx<const ADD: bool>(
        &self,
        x: &[f64],
        y: &mut [f64],
        rows: std::ops::Range<usize>,
    ) {
        self.inner_rows_body::<ADD>(x, y, rows)
    }

    /// Rows 4 ≤ j < n − 4 (every entry present).
    #[inline(always)]
    fn inner_rows_body<const ADD: bool>(
        &self,
        x: &[f64],
        y: &mut [f64],
        rows: std::ops::Range<usize>,
    ) {
        let (lo, hi) = (rows.start, rows.end);
        if lo >= hi {
            return;
        }
        let len = hi - lo;
        let d = &self.diag;
        let (d0, d1, d2, d3, d4) = (
            &d[0][lo..hi],
            &d[1][lo..hi],
            &d[2][lo..hi],
            &d[3][lo..hi],
            &d[4][lo..hi],
        );
        // A(j+k, j) = diag[4-k][j+k].
        let (u3, u2, u1, u0) = (
            &d[3][lo + 1..hi + 1],
            &d[2][lo + 2..hi + 2],
            &d[1][lo + 3..hi + 3],
            &d[0][lo + 4..hi + 4],
        );
        let xs: [&[f64]; 9] = std::array::from_fn(|k| &x[lo + k - 4..hi + k - 4]);
        let y = &mut y[lo..hi];
        for j in 0..len {
            let s = d4[j] * xs[4][j]
                + d0[j] * xs[0][j]
                + d1[j] * xs[1][j]
                + d2[j] * xs[2][j]
                + d3[j] * xs[3][j];
            let y0 = if ADD { y[j] } else { 0.0 };
            y[j] =
                y0 + s + u3[j] * xs[5][j] + u2[j] * xs[6][j] + u1[j] * xs[7][j] + u0[j] * xs[8][j];
        }
    }
}
