//! Newton on the contact unknowns (linear track). A step solves
//! A u = b + L f(Lᵀu) on the window: A the linear part (a0·M + a1·C + K,
//! the same matrix every step while the window stays, so factored once for
//! many steps), b the committed state's right-hand side, L = [l₁ … l_w] the
//! wheels' weights on the rail and f the Hertz forces of the surface under
//! them. With u_r = A⁻¹ b and G = Lᵀ A⁻¹ L (w × w),
//!
//!   u = u_r + A⁻¹ L c,   c = f(s),   s = s_r + G c   (s_r = Lᵀ u_r):
//!
//! Newton on the w contact forces c instead of the window's thousands of
//! rows. A step substitutes forward once (q = L_A⁻¹ b, which gives s_r)
//! and backward once, at the commit, for u itself. G comes from the factor:
//! A = L_A L_Aᵀ (bordered), yⱼ = L_A⁻¹ lⱼ is short (it decays below 1e-20
//! of its peak within ~100 rows), G = yᵢ·yⱼ + pᵢᵀ S⁻¹ pⱼ with pⱼ = Yᵀ yⱼ the
//! bridge's part. The rail's mass at this time step makes G nearly
//! diagonal (a wheel's neighbours 2.5 m away see ~1e-4 of its load), so the
//! Newton step is taken with G's diagonal and refreshed in full only when
//! that is slow.

use super::stepper::{Answer, Solved};
use super::{Location, TrackBridge, NEWTON_REFRESH};
use crate::TrackError;
use nalgebra::{DMatrix, DVector};
use railcosim_coupling::WheelState;
use railcosim_dynamics::{BorderedCholesky, ForwardColumn};
use std::collections::BTreeMap;
use std::ops::Range;

/// The wheels seen through a step's factor.
#[derive(Default)]
pub(super) struct ContactBasis {
    /// Where the wheels act (the basis belongs to these).
    pub locs: Vec<Location>,
    /// yⱼ = L_A⁻¹ lⱼ.
    y: Vec<ForwardColumn>,
    /// G = Lᵀ A⁻¹ L: the surface displacement under wheel i per newton of
    /// load at wheel j (m/N), w × w.
    pub g: DMatrix<f64>,
    /// G's non-zero entries by column, (row, value): a wheel sees its
    /// bogie's and, on the bridge, the bridge's other wheels.
    g_cols: Vec<Vec<(usize, f64)>>,
    /// The wheels in groups that G couples (ascending; no entry of G
    /// between two groups): a bogie, or the wheels on the bridge with
    /// their bogies. Newton's full step is solved group by group.
    blocks: Vec<Vec<usize>>,
    /// P = Yᵀ [y₁ … y_w] (m × w).
    p: DMatrix<f64>,
    /// Q = S⁻¹ P (m × w): the modal coordinates of A⁻¹ L c are −Q c.
    pub q: DMatrix<f64>,
}

impl ContactBasis {
    /// `columns` holds L_A⁻¹ e_d of the DOFs the wheels touched lately
    /// (for this factor): a wheel's yⱼ = Σ wₖ L_A⁻¹ e_dₖ over its weights,
    /// and a wheel meets new DOFs only when it enters an element. `spare`:
    /// an old basis's columns, whose storage is reused.
    pub fn new(
        a: &BorderedCholesky,
        locs: &[Location],
        columns: &mut Columns,
        spare: Vec<ForwardColumn>,
    ) -> ContactBasis {
        // The train moves on: DOFs behind the rearmost wheel are not met again.
        if let Some(rear) = locs.iter().flat_map(|l| l.top.iter().map(|e| e.0)).min() {
            columns.retain(|&d, _| d >= rear);
        }
        let mut spare = spare.into_iter();
        let y: Vec<ForwardColumn> = locs
            .iter()
            .map(|l| {
                for &(d, _) in &l.top {
                    columns.entry(d).or_insert_with(|| {
                        let mut y = ForwardColumn::default();
                        a.forward_sparse(&[(d, 1.0)], &mut y);
                        y
                    });
                }
                combine(l, columns, spare.next().unwrap_or_default())
            })
            .collect();
        Self::of_columns(a, locs, y)
    }

    /// The wheels through a factor met a few times (a nonlinear track's):
    /// each yⱼ = L_A⁻¹ lⱼ substituted from the wheel's own weights (one
    /// sparse substitution a wheel, not one a DOF; four side by side).
    pub fn direct(
        a: &BorderedCholesky,
        locs: &[Location],
        spare: Vec<ForwardColumn>,
    ) -> ContactBasis {
        let mut y = spare;
        y.resize_with(locs.len(), ForwardColumn::default);
        let loads: Vec<&[(usize, f64)]> = locs.iter().map(|l| l.top.as_slice()).collect();
        a.forward_sparse_all(&loads, &mut y);
        Self::of_columns(a, locs, y)
    }

    /// The basis of the wheels at `locs` whose columns are `y`.
    fn of_columns(a: &BorderedCholesky, locs: &[Location], y: Vec<ForwardColumn>) -> ContactBasis {
        let (w, m) = (locs.len(), a.m());
        let mut p = DMatrix::zeros(m, w);
        for (j, yj) in y.iter().enumerate() {
            a.border_dots(yj, &mut p.as_mut_slice()[j * m..(j + 1) * m]);
        }
        // A pair's entry is non-zero where its columns overlap (a bogie's
        // wheels) or both reach the border (the bridge's wheels): only
        // those pairs are summed, and only those wheels solved with S.
        let on_border: Vec<bool> = (0..w)
            .map(|j| p.column(j).iter().any(|x| *x != 0.0))
            .collect();
        let mut q = p.clone();
        for j in (0..w).filter(|&j| on_border[j]) {
            a.schur_solve_in_place(&mut q.as_mut_slice()[j * m..(j + 1) * m]);
        }
        let mut g = DMatrix::zeros(w, w);
        for i in 0..w {
            for j in i..w {
                let (a, b) = (y[i].rows(), y[j].rows());
                let overlap = a.start < b.end && b.start < a.end;
                let both_on_border = on_border[i] && on_border[j];
                if !(overlap || both_on_border) {
                    continue;
                }
                let band = if overlap { y[i].dot(&y[j]) } else { 0.0 };
                let border: f64 = (0..m).map(|c| p[(c, i)] * q[(c, j)]).sum();
                g[(i, j)] = band + border;
                g[(j, i)] = band + border;
            }
        }
        let g_cols: Vec<Vec<(usize, f64)>> = (0..w)
            .map(|j| {
                (0..w)
                    .filter(|&i| g[(i, j)] != 0.0)
                    .map(|i| (i, g[(i, j)]))
                    .collect()
            })
            .collect();
        let blocks = coupled_blocks(&g_cols);
        ContactBasis {
            locs: locs.to_vec(),
            y,
            g,
            g_cols,
            blocks,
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

    /// The columns yⱼ back, for their storage.
    pub fn into_columns(self) -> Vec<ForwardColumn> {
        self.y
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

/// The connected components of the graph of G's non-zeros (`g_cols`, by
/// column), each ascending, in the order of their first wheel.
fn coupled_blocks(g_cols: &[Vec<(usize, f64)>]) -> Vec<Vec<usize>> {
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
    let mut blocks: Vec<Vec<usize>> = Vec::new();
    let mut block_of = vec![usize::MAX; w];
    for i in 0..w {
        let r = find(&mut root, i);
        if block_of[r] == usize::MAX {
            block_of[r] = blocks.len();
            blocks.push(Vec::new());
        }
        blocks[block_of[r]].push(i);
    }
    blocks
}

/// L_A⁻¹ e_d by DOF d, for the rail's current factor.
pub(super) type Columns = BTreeMap<usize, ForwardColumn>;

/// Σ wₖ L_A⁻¹ e_dₖ over the weights of `l` (all in `columns`), in `out`'s
/// storage.
fn combine(l: &Location, columns: &Columns, out: ForwardColumn) -> ForwardColumn {
    let col = |d: usize| &columns[&d];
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
        for (v, x) in values[off..off + c.values.len()].iter_mut().zip(&c.values) {
            *v += w * x;
        }
    }
    ForwardColumn { start, values }
}

/// A step seen from the contacts: its right-hand side through the rail's
/// factor and the wheels through it.
pub(super) struct ContactStep {
    pub step: u64,
    /// q = L_A⁻¹ b_top (zero outside the window).
    pub q: Vec<f64>,
    /// b's modal part.
    pub b_modes: Vec<f64>,
    /// The modal part of u_r = A⁻¹ b.
    pub z: Vec<f64>,
    pub basis: ContactBasis,
    /// s_r = Lᵀ u_r = yⱼ·q − pⱼᵀ z: the surface under each wheel without
    /// contact loads (m).
    pub s_r: Vec<f64>,
    /// The convergence test's scale: the largest of s_r and of the modes
    /// by their midspan deflection (m), at least 1 mm.
    pub umax: f64,
}

/// Jacobi steps (G's diagonal) before the Newton step is taken with all of
/// G at the iterate (an LU of I + K G).
const JACOBI_STEPS: usize = 4;

/// Rows past a window's first row where the rail's factor no longer
/// depends on it (to below 1e-20 relative: it dies out as fast as a
/// point load's column, ~90 rows), so a column there survives a move of
/// the window's start.
const SETTLE_ROWS: usize = 200;

/// Newton on the contact forces stops at this fraction of the global
/// iterations' tolerance: an iteration costs a few w × w products, so it
/// converges well past their answer (and agrees with it within their own
/// tolerance; docs/performance.md).
const CONTACT_TIGHTER: f64 = 1e-3;

impl TrackBridge {
    /// Solve the step on the contact forces (module doc).
    pub(super) fn solve_on_contacts(
        &mut self,
        step: u64,
        wheels: &[WheelState],
        locs: &[Location],
        rough: &[f64],
    ) -> Result<Solved, TrackError> {
        let n = self.n;
        let previous = self.pending.take().filter(|p| p.step == step);
        let mut cs = match self.contact_step.take() {
            Some(c) if c.step == step => c,
            old => {
                let spare = match old {
                    Some(old) => {
                        self.buffers.recycle(old.q);
                        old.basis.y
                    }
                    None => Vec::new(),
                };
                self.contact_step_for(step, wheels, locs, spare)?
            }
        };
        let mut c = match previous {
            // This step's last answer, for the same wheel places.
            Some(Solved {
                answer: Answer::Contacts(c),
                ..
            }) if cs.basis.locs == locs => c,
            previous => {
                // The surface where the step's last answer (or the
                // predictor) left it; its forces start the iteration.
                let at = |u: &[f64]| -> Vec<f64> {
                    let (t, b) = u.split_at(n);
                    locs.iter().map(|l| l.value(t, b)).collect()
                };
                let surface = match previous {
                    Some(Solved {
                        answer: Answer::Contacts(c),
                        ..
                    }) => at(&self.contact_answer(&cs, &c)),
                    Some(Solved {
                        answer: Answer::Full { u, .. },
                        ..
                    }) => at(&u),
                    None => locs.iter().map(|l| self.predicted_surface(l)).collect(),
                };
                self.set_basis(&mut cs, locs);
                wheels
                    .iter()
                    .enumerate()
                    .map(|(j, w)| self.force(j, w, surface[j], rough[j]))
                    .collect::<Result<_, _>>()?
            }
        };
        let result = self.contact_newton_iterations(&cs, step, wheels, rough, &mut c, false);
        self.contact_step = Some(cs);
        let (forces, iterations) = result?;
        self.count_iterations(iterations);
        Ok(Solved {
            step,
            answer: Answer::Contacts(c),
            wheels: wheels.to_vec(),
            forces,
        })
    }

    /// The iterations on c = f(s_r + G c); the forces at the answer and
    /// the iterations taken. With `compliance_in_g` G holds each wheel's
    /// −c on its diagonal and f is `contact_beside_compliance` (no
    /// iteration a wheel), else f is `wheel_contact` at the surface.
    pub(super) fn contact_newton_iterations(
        &self,
        cs: &ContactStep,
        step: u64,
        wheels: &[WheelState],
        rough: &[f64],
        c: &mut [f64],
        compliance_in_g: bool,
    ) -> Result<(Vec<f64>, usize), TrackError> {
        let f = |j: usize, s: f64| -> Result<(f64, f64), TrackError> {
            match compliance_in_g {
                true => Ok(self.contact_beside_compliance(j, &wheels[j], s, rough[j])),
                false => self.force_and_tangent(j, &wheels[j], s, rough[j]),
            }
        };
        let (m, nw) = (self.m, wheels.len());
        let g = &cs.basis.g;
        let tol = (CONTACT_TIGHTER * self.newton_tol).max(1e-14) * cs.umax;
        let mut s = cs.s_r.clone();
        cs.basis.add_g(c, &mut s);
        let (mut forces, mut k) = (vec![0.0; nw], vec![0.0; nw]);
        let (mut rho, mut ds) = (vec![0.0; nw], vec![0.0; nw]);
        // The LU of I + K G, one per block of G.
        let mut full: Option<Vec<nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>>> = None;
        let mut iterations = 0;
        loop {
            iterations += 1;
            for j in 0..nw {
                (forces[j], k[j]) = f(j, s[j])?;
                rho[j] = forces[j] - c[j];
            }
            // (I + K G) Δc = ρ: with G's diagonal, or all of it.
            let dc: Vec<f64> = match &full {
                Some(lus) => {
                    let mut dc = vec![0.0; nw];
                    for (block, lu) in cs.basis.blocks.iter().zip(lus) {
                        let r = DVector::from_iterator(block.len(), block.iter().map(|&j| rho[j]));
                        let x = lu
                            .solve(&r)
                            .ok_or(TrackError::NotConverged { step, iterations })?;
                        for (&j, xj) in block.iter().zip(x.iter()) {
                            dc[j] = *xj;
                        }
                    }
                    dc
                }
                None => (0..nw).map(|j| rho[j] / (1.0 + k[j] * g[(j, j)])).collect(),
            };
            ds.iter_mut().for_each(|x| *x = 0.0);
            cs.basis.add_g(&dc, &mut ds);
            let mut inc: f64 = 0.0;
            for j in 0..nw {
                c[j] += dc[j];
                s[j] += ds[j];
                if wheels[j].prescribed_force_n.is_none() {
                    inc = inc.max(ds[j].abs());
                }
            }
            // The modes' increment, −Q Δc, by their midspan deflection.
            for mode in 0..m {
                let dq: f64 = (0..nw).map(|j| cs.basis.q[(mode, j)] * dc[j]).sum();
                inc = inc.max((dq * self.mode_scale(mode)).abs());
            }
            if inc <= tol {
                break;
            }
            if iterations >= self.newton_max {
                return Err(TrackError::NotConverged { step, iterations });
            }
            if iterations >= JACOBI_STEPS
                && (iterations - JACOBI_STEPS).is_multiple_of(NEWTON_REFRESH)
            {
                let mut kt = vec![0.0; nw];
                for (j, w) in wheels.iter().enumerate() {
                    if w.prescribed_force_n.is_none() {
                        kt[j] = f(j, s[j])?.1;
                    }
                }
                let lus = cs
                    .basis
                    .blocks
                    .iter()
                    .map(|block| {
                        let mut a = DMatrix::identity(block.len(), block.len());
                        for (r, &j) in block.iter().enumerate() {
                            for (c, &i) in block.iter().enumerate() {
                                a[(r, c)] += kt[j] * g[(j, i)];
                            }
                        }
                        a.lu()
                    })
                    .collect();
                full = Some(lus);
            }
        }
        let forces = (0..nw)
            .map(|j| Ok(f(j, s[j])?.0))
            .collect::<Result<_, TrackError>>()?;
        Ok((forces, iterations))
    }

    /// The step's first request: the rail's factor on the window (kept
    /// while the window stays), u_r = A⁻¹ b, the wheels at `locs` through
    /// the factor and the convergence scale.
    fn contact_step_for(
        &mut self,
        step: u64,
        wheels: &[WheelState],
        locs: &[Location],
        spare: Vec<ForwardColumn>,
    ) -> Result<ContactStep, TrackError> {
        let rows = self.window(wheels);
        let old = self.rail.as_ref().map(|a| a.active());
        if old.as_ref() != Some(&rows) {
            let mut a = match self.rail.take() {
                Some(f) => f.into_storage(),
                None => self.j_lin.clone(),
            };
            a.copy_active_from(&self.j_lin, rows.clone());
            // A new factor. Its rows before the old window's end are the old
            // ones, but for the change at its first row, which dies out
            // within SETTLE_ROWS (to the same bits: a test checks the kept
            // columns against fresh ones): the columns past that keep.
            let keep = old.map_or(0..0, |o| {
                o.start.max(rows.start) + SETTLE_ROWS..o.end.min(rows.end)
            });
            self.columns
                .borrow_mut()
                .retain(|_, c| keep.contains(&c.start) && c.rows().end <= keep.end);
            self.rail = Some(a.factor().map_err(TrackError::Solver)?);
        }
        let rail = self.rail.as_ref().expect("just factored");
        let (mut q, mut b_modes) = self.committed_rhs(&rows);
        self.subtract_held(&rows, &mut q, &mut b_modes);
        rail.forward_in_place(&mut q);
        let mut z = b_modes.clone();
        rail.border_answer(&q, &mut z);
        let mut umax: f64 = 1e-3;
        for (j, zj) in z.iter().enumerate() {
            umax = umax.max((zj * self.mode_scale(j)).abs());
        }
        let basis = ContactBasis::new(rail, locs, &mut self.columns.borrow_mut(), spare);
        let s_r = basis.surface(&q, &z);
        for s in &s_r {
            umax = umax.max(s.abs());
        }
        Ok(ContactStep {
            step,
            q,
            b_modes,
            z,
            basis,
            s_r,
            umax,
        })
    }

    /// The wheels at `locs` (a later request's, moved) through the rail's
    /// factor.
    fn set_basis(&self, cs: &mut ContactStep, locs: &[Location]) {
        if cs.basis.locs == locs {
            return;
        }
        let rail = self.rail.as_ref().expect("factored with the step");
        let spare = std::mem::take(&mut cs.basis.y);
        cs.basis = ContactBasis::new(rail, locs, &mut self.columns.borrow_mut(), spare);
        cs.s_r = cs.basis.surface(&cs.q, &cs.z);
        for s in &cs.s_r {
            cs.umax = cs.umax.max(s.abs());
        }
    }

    /// The surface at `l` of the constant-acceleration predictor (m).
    fn predicted_surface(&self, l: &Location) -> f64 {
        let top: f64 = l.top.iter().map(|&(i, w)| w * self.predicted(i)).sum();
        let bottom: f64 = l
            .bottom
            .iter()
            .enumerate()
            .map(|(j, w)| w * self.predicted(self.n + j))
            .sum();
        top + bottom
    }

    /// The window of the rail's factor.
    fn rail_rows(&self) -> Range<usize> {
        self.rail.as_ref().map(|a| a.active()).unwrap_or(0..self.n)
    }

    /// b −= the linear part's coupling to the held rows next to the window
    /// (what a product with u over the window's rows would include).
    pub(super) fn subtract_held(&self, rows: &Range<usize>, rt: &mut [f64], rb: &mut [f64]) {
        let (band, u) = (&self.j_lin.band, &self.committed.u);
        let hw = band.half_bandwidth();
        let below = rows.start.saturating_sub(hw)..rows.start;
        let above = rows.end..(rows.end + hw).min(self.n);
        for j in below.chain(above) {
            for i in j.saturating_sub(hw).max(rows.start)..(j + hw + 1).min(rows.end) {
                rt[i] -= band.get(i, j) * u[j];
            }
        }
        for r in self.j_lin.border_rows().filter(|r| !rows.contains(r)) {
            for (c, x) in rb.iter_mut().enumerate() {
                *x -= self.j_lin.border[(r, c)] * u[r];
            }
        }
    }

    /// u = u_r + A⁻¹ L c = A⁻¹(b + L c): L_A⁻¹(b + L c) = q + Σ yⱼcⱼ, then
    /// the border and the backward substitution.
    fn contact_answer(&self, cs: &ContactStep, c: &[f64]) -> Vec<f64> {
        let n = self.n;
        let mut u = self.buffers.copy_of(&self.committed.u);
        let Some(rail) = &self.rail else {
            return u;
        };
        let mut t = self.buffers.copy_of(&cs.q);
        cs.basis.add_loads(c, &mut t);
        let mut b = cs.b_modes.clone();
        rail.solve_after_forward(&mut t, &mut b);
        let rows = rail.active();
        u[rows.clone()].copy_from_slice(&t[rows]);
        u[n..].copy_from_slice(&b);
        self.buffers.recycle(t);
        u
    }

    /// The displacement of step `step`'s answer c and the rows it solved.
    pub(super) fn contact_displacement(
        &self,
        step: u64,
        c: &[f64],
    ) -> Option<(Vec<f64>, Range<usize>)> {
        let cs = self.contact_step.as_ref().filter(|cs| cs.step == step)?;
        Some((self.contact_answer(cs, c), self.rail_rows()))
    }
}

#[cfg(test)]
mod tests {
    use super::super::TrackBridge;
    use railcosim_coupling::WheelState;
    use railcosim_scenario::Scenario;

    /// A one-car train of rigid wheels rolling onto the bridge: the forces
    /// of Newton on the contact forces against the global iterations at a
    /// tolerance 1e4 below the default, step by step, on the linear track
    /// and on the nonlinear one (contact_cubic.rs).
    fn contacts_against_global_iterations(track: &str) {
        let run = |contact: bool| {
            let o: Vec<String> = [
                "train.cars=1",
                "run.approach_m=2",
                "integration.newton_tolerance=1e-12",
                &format!("integration.contact_newton={contact}"),
                &format!("track.model={track}"),
            ]
            .iter()
            .map(|s| s.to_string())
            .collect();
            let s = Scenario::load(None, &o).unwrap();
            let p = s.static_axle_load_n();
            let x0 = s.front_axle_start_m();
            let mut wheels: Vec<WheelState> = s
                .axle_offsets_m()
                .iter()
                .map(|o| WheelState {
                    x_m: x0 - o,
                    // A wheelset's step compliance, as a vehicle's response
                    // gives it (the unsprung mass m's, ~−β Δt²/m ≈ −2e-11
                    // m/N here; ten times that to weigh): the wheel gives
                    // way under the change of its force.
                    compliance_m_per_n: -2e-10,
                    assumed_force_n: p,
                    ..Default::default()
                })
                .collect();
            let mut tb = TrackBridge::new(&s, &wheels, &[p; 4]).unwrap();
            let dx = s.run.speed_ms() * s.run.dt_s;
            let mut out = Vec::new();
            for step in 0..500 {
                for w in wheels.iter_mut() {
                    w.x_m += dx;
                    // A wheel that moves a little between two requests.
                    w.w_m = 1e-5 * (0.05 * step as f64).sin();
                }
                tb.solve(&wheels).unwrap();
                let mut second = wheels.clone();
                second[1].w_m += 2e-6;
                let f = tb.solve(&second).unwrap();
                tb.commit().unwrap();
                out.push(f);
            }
            let path = if track == "linear" {
                tb.rail.is_some()
            } else {
                tb.cubic_step.is_some()
            };
            assert_eq!(path, contact, "the path taken");
            assert!(tb.cache.is_some() != contact, "the global iterations");
            if contact && track == "linear" {
                // The columns kept across the window's moves are fresh ones,
                // bit for bit: the factor's rows there are the same bits
                // (what a resumed run, which starts with none, relies on).
                let rail = tb.rail.as_ref().unwrap();
                let cols = tb.columns.borrow();
                assert!(cols.len() >= 8, "{} columns", cols.len());
                for (&d, c) in cols.iter() {
                    let mut fresh = railcosim_dynamics::ForwardColumn::default();
                    rail.forward_sparse(&[(d, 1.0)], &mut fresh);
                    assert_eq!(c.start, fresh.start);
                    for (a, b) in c.values.iter().zip(&fresh.values) {
                        assert_eq!(a.to_bits(), b.to_bits(), "DOF {d}: {a} vs {b}");
                    }
                }
            }
            (out, p, wheels[0].x_m)
        };
        let ((on, p, x), (global, ..)) = (run(true), run(false));
        // The front wheel ends 14 m onto the bridge: its modes are in play.
        assert!(x > 10.0, "{x}");
        for (step, (a, b)) in on.iter().zip(&global).enumerate() {
            for (j, (fa, fb)) in a.iter().zip(b).enumerate() {
                // Both converge far below 1e-10 of the axle load; the
                // difference is their iteration errors.
                assert!(
                    (fa - fb).abs() <= 1e-9 * p,
                    "{track} track, step {step} wheel {j}: {fa} vs {fb}"
                );
            }
        }
    }

    #[test]
    fn newton_on_the_contacts_gives_the_global_iterations_forces() {
        contacts_against_global_iterations("linear");
    }

    #[test]
    fn the_nonlinear_tracks_passes_give_the_global_iterations_forces() {
        contacts_against_global_iterations("nonlinear");
    }
}
