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

mod basis;
mod columns;

pub(super) use basis::ContactBasis;
pub(super) use columns::Columns;

use super::stepper::{Answer, Solved};
use super::{Location, TrackBridge, NEWTON_REFRESH};
use crate::TrackError;
use nalgebra::{DMatrix, DVector};
use railcosim_coupling::WheelState;
use std::ops::Range;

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
                        old.basis
                    }
                    None => ContactBasis::default(),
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
        // The iteration's vectors in storage kept across solves.
        let mut scratch = self.newton_scratch.borrow_mut();
        let [s, forces, k, rho, ds, dc] = &mut *scratch;
        for v in [&mut *forces, &mut *k, &mut *rho, &mut *ds, &mut *dc] {
            v.clear();
            v.resize(nw, 0.0);
        }
        s.clear();
        s.extend_from_slice(&cs.s_r);
        cs.basis.add_g(c, s);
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
            match &full {
                Some(lus) => {
                    dc.iter_mut().for_each(|x| *x = 0.0);
                    for (block, lu) in cs.basis.blocks.iter().zip(lus) {
                        let r = DVector::from_iterator(block.len(), block.iter().map(|&j| rho[j]));
                        let x = lu
                            .solve(&r)
                            .ok_or(TrackError::NotConverged { step, iterations })?;
                        for (&j, xj) in block.iter().zip(x.iter()) {
                            dc[j] = *xj;
                        }
                    }
                }
                None => {
                    for j in 0..nw {
                        dc[j] = rho[j] / (1.0 + k[j] * g[(j, j)]);
                    }
                }
            }
            ds.iter_mut().for_each(|x| *x = 0.0);
            cs.basis.add_g(dc, ds);
            let mut inc: f64 = 0.0;
            for j in 0..nw {
                c[j] += dc[j];
                s[j] += ds[j];
                if wheels[j].prescribed_force_n.is_none() {
                    inc = inc.max(ds[j].abs());
                }
            }
            // The modes' increment, −Q Δc, by their midspan deflection (Q's
            // other columns are zero: their terms would add zeros).
            for mode in 0..m {
                let dq: f64 = cs
                    .basis
                    .on_border
                    .iter()
                    .map(|&j| cs.basis.q[(mode, j)] * dc[j])
                    .sum();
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
        spare: ContactBasis,
    ) -> Result<ContactStep, TrackError> {
        let rows = self.window(wheels);
        let old = self.rail.as_ref().map(|a| a.active());
        if old.as_ref() != Some(&rows) {
            // A new factor: the old one's rows are kept where the move left
            // them the same bits (BorderedCholesky::refactor_moved), and so
            // are the columns that lie within them.
            let (rail, kept) = match self.rail.take() {
                Some(f) => f.refactor_moved(&self.j_lin, rows.clone()),
                None => {
                    let mut a = self.j_lin.clone();
                    a.copy_active_from(&self.j_lin, rows.clone());
                    a.factor().map(|f| (f, 0..0))
                }
            }
            .map_err(TrackError::Solver)?;
            // A column that reaches the kept rows' end may have been cut
            // by the old window's end: it goes too.
            self.columns.borrow_mut().keep_within(kept);
            self.rail = Some(rail);
        }
        let rail = self.rail.as_ref().expect("just factored");
        let (mut q, mut b_modes) = self.committed_rhs(&rows);
        self.subtract_held(&rows, &mut q, &mut b_modes);
        // On the window's rows only: nothing reads q elsewhere (the
        // surface, the border and the commit take the window's rows).
        rail.forward_active_in_place(&mut q);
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
        let spare = std::mem::take(&mut cs.basis);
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

    /// Step `step`'s answer c for its commit: the window's rows t (n long,
    /// exact on the returned rows) and the modes b, computed in the contact
    /// step's own q, without the two n-long copies `contact_answer` makes.
    /// The contact step is spent (a later solve builds its own).
    pub(super) fn take_contact_answer(
        &mut self,
        step: u64,
        c: &[f64],
    ) -> Option<(Vec<f64>, Vec<f64>, Range<usize>)> {
        let rail = self.rail.as_ref()?;
        let cs = self.contact_step.as_mut().filter(|cs| cs.step == step)?;
        let mut t = std::mem::take(&mut cs.q);
        cs.step = u64::MAX;
        cs.basis.add_loads(c, &mut t);
        let mut b = cs.b_modes.clone();
        rail.solve_after_forward(&mut t, &mut b);
        Some((t, b, rail.active()))
    }
}

#[cfg(test)]
mod tests;
