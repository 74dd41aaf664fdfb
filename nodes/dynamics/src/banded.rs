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

/// Symmetric positive-definite matrix in lower band storage:
/// entry (i, j) with i − bw ≤ j ≤ i at `data[i * (bw + 1) + (j + bw − i)]`.
#[derive(Debug, Clone, PartialEq)]
pub struct BandedSpd {
    n: usize,
    bw: usize,
    data: Vec<f64>,
    factored: bool,
    /// 1/L(i,i) after factorisation: substitutions multiply instead of divide.
    inv_diag: Vec<f64>,
}

impl BandedSpd {
    pub fn zeros(n: usize, half_bandwidth: usize) -> Self {
        BandedSpd {
            n,
            bw: half_bandwidth,
            data: vec![0.0; n * (half_bandwidth + 1)],
            factored: false,
            inv_diag: Vec::new(),
        }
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
        let bw = self.bw;
        let w = bw + 1;
        for i in 0..self.n {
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

    /// In-place Cholesky A = L Lᵀ.
    pub fn factor(&mut self) -> Result<(), DynamicsError> {
        let (n, bw) = (self.n, self.bw);
        let w = bw + 1;
        for i in 0..n {
            let j0 = i.saturating_sub(bw);
            for j in j0..=i {
                // L(i,j) = (A(i,j) - Σ_k L(i,k) L(j,k)) / L(j,j), k from max(i,j)-bw.. j-1
                let k0 = j0.max(j.saturating_sub(bw));
                let mut s = self.data[i * w + (j + bw - i)];
                for k in k0..j {
                    s -= self.data[i * w + (k + bw - i)] * self.data[j * w + (k + bw - j)];
                }
                if j == i {
                    if s <= 0.0 || !s.is_finite() {
                        return Err(DynamicsError::NotPositiveDefinite { index: i, pivot: s });
                    }
                    self.data[i * w + bw] = s.sqrt();
                } else {
                    self.data[i * w + (j + bw - i)] = s / self.data[j * w + bw];
                }
            }
        }
        self.inv_diag = (0..n).map(|i| 1.0 / self.data[i * w + bw]).collect();
        self.factored = true;
        Ok(())
    }

    /// Solve A x = b in place (after `factor`).
    pub fn solve_in_place(&self, b: &mut [f64]) {
        self.forward_in_place(b, 0);
        self.backward_in_place(b);
    }

    /// L y = b in place, for a b whose entries before `start` are zero.
    pub fn forward_in_place(&self, b: &mut [f64], start: usize) {
        assert!(self.factored, "BandedSpd::solve before factor");
        let bw = self.bw;
        let w = bw + 1;
        for i in start..self.n {
            let k0 = i.saturating_sub(bw).max(start);
            let row = &self.data[i * w + (k0 + bw - i)..i * w + bw];
            let s: f64 = row.iter().zip(&b[k0..i]).map(|(l, x)| l * x).sum();
            b[i] = (b[i] - s) * self.inv_diag[i];
        }
    }

    /// Lᵀ x = y in place (column sweep: row i of L is contiguous).
    pub fn backward_in_place(&self, b: &mut [f64]) {
        assert!(self.factored, "BandedSpd::solve before factor");
        let bw = self.bw;
        let w = bw + 1;
        for i in (0..self.n).rev() {
            let xi = b[i] * self.inv_diag[i];
            b[i] = xi;
            let k0 = i.saturating_sub(bw);
            let row = &self.data[i * w + (k0 + bw - i)..i * w + bw];
            for (bk, l) in b[k0..i].iter_mut().zip(row) {
                *bk -= l * xi;
            }
        }
    }

    pub fn to_dense(&self) -> DMatrix<f64> {
        DMatrix::from_fn(self.n, self.n, |i, j| self.get(i, j))
    }
}

/// [B E; Eᵀ D] with B banded (n×n), E dense (n×m) but non-zero only in the
/// rows `border_start..`, D dense (m×m). With B = L Lᵀ and Y = L⁻¹E (zero
/// above `border_start`, so a forward substitution from there), the Schur
/// complement is S = D − YᵀY: no backward solves for the border.
#[derive(Debug, Clone)]
pub struct BorderedSpd {
    pub band: BandedSpd,
    pub border: DMatrix<f64>,
    pub corner: DMatrix<f64>,
    /// First row where `border` may be non-zero.
    pub border_start: usize,
    y: DMatrix<f64>,
    schur: Option<nalgebra::Cholesky<f64, nalgebra::Dyn>>,
}

impl BorderedSpd {
    pub fn zeros(n: usize, half_bandwidth: usize, m: usize) -> Self {
        BorderedSpd {
            band: BandedSpd::zeros(n, half_bandwidth),
            border: DMatrix::zeros(n, m),
            corner: DMatrix::zeros(m, m),
            border_start: 0,
            y: DMatrix::zeros(n, m),
            schur: None,
        }
    }

    pub fn n(&self) -> usize {
        self.band.n
    }

    pub fn m(&self) -> usize {
        self.corner.nrows()
    }

    /// Factor B, then form and factor the Schur complement.
    pub fn factor(&mut self) -> Result<(), DynamicsError> {
        self.band.factor()?;
        let (n, m, r0) = (self.n(), self.m(), self.border_start.min(self.n()));
        let mut col = vec![0.0; n];
        for c in 0..m {
            col.iter_mut().for_each(|x| *x = 0.0);
            for r in r0..n {
                col[r] = self.border[(r, c)];
            }
            self.band.forward_in_place(&mut col, r0);
            for r in r0..n {
                self.y[(r, c)] = col[r];
            }
        }
        if m > 0 {
            let mut s = self.corner.clone();
            for i in 0..m {
                for j in 0..=i {
                    let mut acc = 0.0;
                    for r in r0..n {
                        acc += self.y[(r, i)] * self.y[(r, j)];
                    }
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

    /// Solve in place: `top` has n entries, `bottom` m.
    pub fn solve_in_place(&self, top: &mut [f64], bottom: &mut [f64]) {
        let (n, m, r0) = (self.n(), self.m(), self.border_start.min(self.n()));
        self.band.forward_in_place(top, 0);
        if let Some(s) = &self.schur {
            let mut g = DVector::from_column_slice(bottom);
            let ys = self.y.as_slice();
            for c in 0..m {
                let col = &ys[c * n + r0..(c + 1) * n];
                g[c] -= col.iter().zip(&top[r0..]).map(|(a, b)| a * b).sum::<f64>();
            }
            let z = s.solve(&g);
            for c in 0..m {
                let col = &ys[c * n + r0..(c + 1) * n];
                let zc = z[c];
                for (t, a) in top[r0..].iter_mut().zip(col) {
                    *t -= a * zc;
                }
            }
            bottom.copy_from_slice(z.as_slice());
        }
        self.band.backward_in_place(top);
    }

    /// y += A x (before factorisation).
    pub fn mul_add(
        &self,
        x_top: &[f64],
        x_bottom: &[f64],
        y_top: &mut [f64],
        y_bottom: &mut [f64],
    ) {
        self.band.mul_add(x_top, y_top);
        let (n, m, r0) = (self.n(), self.m(), self.border_start.min(self.n()));
        let es = self.border.as_slice();
        for c in 0..m {
            let col = &es[c * n + r0..(c + 1) * n];
            let mut acc = 0.0;
            let xb = x_bottom[c];
            for ((yt, xt), e) in y_top[r0..].iter_mut().zip(&x_top[r0..]).zip(col) {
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
