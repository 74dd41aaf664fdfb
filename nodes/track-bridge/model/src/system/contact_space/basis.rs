//! The wheels seen through a step's factor: yⱼ = L_A⁻¹ lⱼ, G = Lᵀ A⁻¹ L
//! and its coupled groups, and the forward columns a location combines.

use super::super::Location;
use super::Columns;
use nalgebra::DMatrix;
use railcosim_dynamics::{simd, BorderedCholesky, ForwardColumn};
/// The wheels seen through a step's factor.
#[derive(Default)]
pub(in crate::system) struct ContactBasis {
    /// Where the wheels act (the basis belongs to these).
    pub locs: Vec<Location>,
    /// yⱼ = L_A⁻¹ lⱼ.
    pub(super) y: Vec<ForwardColumn>,
    /// G = Lᵀ A⁻¹ L: the surface displacement under wheel i per newton of
    /// load at wheel j (m/N), w × w.
    pub g: DMatrix<f64>,
    /// G's non-zero entries by column, (row, value): a wheel sees its
    /// bogie's and, on the bridge, the bridge's other wheels.
    g_cols: Vec<Vec<(usize, f64)>>,
    /// The wheels in groups that G couples (ascending; no entry of G
    /// between two groups): a bogie, or the wheels on the bridge with
    /// their bogies. Newton's full step is solved group by group.
    pub(super) blocks: Vec<Vec<usize>>,
    /// The wheels whose column of P (and of Q) is not zero, ascending.
    pub(super) on_border: Vec<usize>,
    /// The rows of each yⱼ.
    rows: Vec<std::ops::Range<usize>>,
    /// P = Yᵀ [y₁ … y_w] (m × w).
    p: DMatrix<f64>,
    /// Q = S⁻¹ P (m × w): the modal coordinates of A⁻¹ L c are −Q c.
    pub q: DMatrix<f64>,
}

impl ContactBasis {
    /// `columns` holds L_A⁻¹ e_d of the DOFs the wheels touched lately
    /// (for this factor): a wheel's yⱼ = Σ wₖ L_A⁻¹ e_dₖ over its weights,
    /// and a wheel meets new DOFs only when it enters an element. `old`:
    /// an old basis, whose storage is reused (a step builds three; their
    /// allocations were a fifth of a step's heap traffic, issue 30).
    pub fn new(
        a: &BorderedCholesky,
        locs: &[Location],
        columns: &mut Columns,
        mut old: ContactBasis,
    ) -> ContactBasis {
        // The train moves on: DOFs behind the rearmost wheel are not met again.
        if let Some(rear) = locs.iter().flat_map(|l| l.top.iter().map(|e| e.0)).min() {
            columns.drop_before(rear);
        }
        let mut spare = std::mem::take(&mut old.y).into_iter();
        let y: Vec<ForwardColumn> = locs
            .iter()
            .map(|l| {
                for &(d, _) in &l.top {
                    columns.ensure(d, |y| a.forward_sparse(&[(d, 1.0)], y));
                }
                combine(l, columns, spare.next().unwrap_or_default())
            })
            .collect();
        Self::of_columns(a, locs, y, old)
    }

    /// The wheels through a factor met a few times (a nonlinear track's):
    /// each yⱼ = L_A⁻¹ lⱼ substituted from the wheel's own weights (one
    /// sparse substitution a wheel, not one a DOF; four side by side).
    pub fn direct(a: &BorderedCholesky, locs: &[Location], mut old: ContactBasis) -> ContactBasis {
        let mut y = std::mem::take(&mut old.y);
        y.resize_with(locs.len(), ForwardColumn::default);
        let loads: Vec<&[(usize, f64)]> = locs.iter().map(|l| l.top.as_slice()).collect();
        a.forward_sparse_all(&loads, &mut y);
        Self::of_columns(a, locs, y, old)
    }

    /// The basis of the wheels at `locs` whose columns are `y`, in `old`'s
    /// storage.
    fn of_columns(
        a: &BorderedCholesky,
        locs: &[Location],
        y: Vec<ForwardColumn>,
        old: ContactBasis,
    ) -> ContactBasis {
        let (w, m) = (locs.len(), a.m());
        // Every entry of P is written below: no zeroing.
        let mut p = old.p;
        if p.shape() != (m, w) {
            p = DMatrix::zeros(m, w);
        }
        for (j, yj) in y.iter().enumerate() {
            a.border_dots(yj, &mut p.as_mut_slice()[j * m..(j + 1) * m]);
        }
        // A pair's entry is non-zero where its columns overlap (a bogie's
        // wheels) or both reach the border (the bridge's wheels): only
        // those pairs are summed, and only those wheels solved with S.
        let on_border: Vec<bool> = (0..w)
            .map(|j| p.column(j).iter().any(|x| *x != 0.0))
            .collect();
        let mut q = old.q;
        if q.shape() == p.shape() {
            q.copy_from(&p);
        } else {
            q = p.clone();
        }
        for j in (0..w).filter(|&j| on_border[j]) {
            a.schur_solve_in_place(&mut q.as_mut_slice()[j * m..(j + 1) * m]);
        }
        // G zeroed where the old basis wrote it (its g_cols hold every
        // non-zero), not entry by entry: most of G is zero.
        let mut g = old.g;
        if g.shape() == (w, w) {
            for (j, col) in old.g_cols.iter().enumerate() {
                for &(i, _) in col {
                    g[(i, j)] = 0.0;
                }
            }
        } else {
            g = DMatrix::zeros(w, w);
        }
        // G's non-zeros by column as the pairs are found (each column's rows
        // ascending: those above the diagonal come from earlier rows' passes).
        let mut g_cols = old.g_cols;
        g_cols.resize_with(w, Vec::new);
        g_cols.iter_mut().for_each(Vec::clear);
        let mut rows = old.rows;
        rows.clear();
        rows.extend(y.iter().map(ForwardColumn::rows));
        for i in 0..w {
            for j in i..w {
                let (a, b) = (&rows[i], &rows[j]);
                let overlap = a.start < b.end && b.start < a.end;
                let both_on_border = on_border[i] && on_border[j];
                if !(overlap || both_on_border) {
                    continue;
                }
                let band = if overlap { y[i].dot(&y[j]) } else { 0.0 };
                let border: f64 = (0..m).map(|c| p[(c, i)] * q[(c, j)]).sum();
                let v = band + border;
                g[(i, j)] = v;
                g[(j, i)] = v;
                if v != 0.0 {
                    g_cols[j].push((i, v));
                    if i != j {
                        g_cols[i].push((j, v));
                    }
                }
            }
        }
        let blocks = coupled_blocks(&g_cols, old.blocks);
        let mut border_wheels = old.on_border;
        border_wheels.clear();
        border_wheels.extend((0..w).filter(|&j| on_border[j]));
        let mut kept = old.locs;
        copy_locations(&mut kept, locs);
        ContactBasis {
            locs: kept,
            y,
            g,
            g_cols,
            blocks,
            on_border: border_wheels,
            rows,
            p,
            q,
        }
    }

    /// s_r = Lᵀ A⁻¹ b = yⱼ·q − pⱼᵀ z from q = L_A⁻¹ b's top and z, the
    /// modal part of A⁻¹ b (m).
    pub fn surface(&self, q: &[f64], z: &[f64]) -> Vec<f64> {
        (0..self.y.len())
            .map(|j| {
                let border: f64 = z
                    .iter()
                    .enumerate()
                    .map(|(c, zc)| self.p[(c, j)] * zc)
                    .sum();
                self.y[j].dot_rows(q) - border
            })
            .collect()
    }

    /// t += Σ yⱼcⱼ: L_A⁻¹ L c added to a forward-substituted right-hand side.
    pub fn add_loads(&self, c: &[f64], t: &mut [f64]) {
        for (yj, cj) in self.y.iter().zip(c) {
            yj.add_scaled_to(*cj, t);
        }
    }

    /// G(j, j) += d (a wheel's compliance taken into G).
    pub fn shift_diagonal(&mut self, j: usize, d: f64) {
        self.g[(j, j)] += d;
        let at = self.g_cols[j]
            .iter()
            .position(|&(i, _)| i == j)
            .expect("G's diagonal is non-zero");
        self.g_cols[j][at].1 = self.g[(j, j)];
    }

    /// s += G x.
    pub fn add_g(&self, x: &[f64], s: &mut [f64]) {
        for (col, xj) in self.g_cols.iter().zip(x) {
            for &(i, gij) in col {
                s[i] += gij * xj;
            }
        }
    }
}

/// `dst` = `src`, in `dst`'s vectors where it has them.
fn copy_locations(dst: &mut Vec<Location>, src: &[Location]) {
    dst.truncate(src.len());
    for (d, s) in dst.iter_mut().zip(src) {
        d.top.clone_from(&s.top);
        d.bottom.clone_from(&s.bottom);
    }
    let have = dst.len();
    dst.extend(src[have..].iter().cloned());
}

/// The connected components of the graph of G's non-zeros (`g_cols`, by
/// column), each ascending, in the order of their first wheel; in `out`'s
/// vectors.
fn coupled_blocks(g_cols: &[Vec<(usize, f64)>], mut out: Vec<Vec<usize>>) -> Vec<Vec<usize>> {
    let w = g_cols.len();
    // Union-find, the smaller index the root.
    let mut root: Vec<usize> = (0..w).collect();
    fn find(root: &mut [usize], mut i: usize) -> usize {
        while root[i] != i {
            root[i] = root[root[i]];
            i = root[i];
        }
        i
    }
    for (j, col) in g_cols.iter().enumerate() {
        for &(i, _) in col {
            let (a, b) = (find(&mut root, i), find(&mut root, j));
            root[a.max(b)] = a.min(b);
        }
    }
    let mut used = 0;
    let mut block_of = vec![usize::MAX; w];
    for i in 0..w {
        let r = find(&mut root, i);
        if block_of[r] == usize::MAX {
            block_of[r] = used;
            match out.get_mut(used) {
                Some(b) => b.clear(),
                None => out.push(Vec::new()),
            }
            used += 1;
        }
        out[block_of[r]].push(i);
    }
    out.truncate(used);
    out
}

/// Σ wₖ L_A⁻¹ e_dₖ over the weights of `l` (all in `columns`), in `out`'s
/// storage.
fn combine(l: &Location, columns: &Columns, out: ForwardColumn) -> ForwardColumn {
    let col = |d: usize| columns.get(d);
    let start = l.top.iter().map(|&(d, _)| col(d).start).min().unwrap_or(0);
    let end = l
        .top
        .iter()
        .map(|&(d, _)| col(d).rows().end)
        .max()
        .unwrap_or(start);
    let mut values = out.values;
    values.clear();
    values.resize(end - start, 0.0);
    for (c, w) in l.top.iter().map(|&(d, w)| (col(d), w)) {
        let off = c.start - start;
        simd::axpy(w, &c.values, &mut values[off..off + c.values.len()]);
    }
    ForwardColumn { start, values }
}
