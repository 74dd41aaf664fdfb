//! One Newmark step of the track-bridge: the committed state's right-hand
//! side, the iteration matrix, modified Newton with a refreshed tangent on
//! the contacts and cubic springs (the commit: commit.rs).

use super::{Location, TrackBridge};
use crate::TrackError;
use railcosim_coupling::WheelState;
use railcosim_dynamics::{simd, BorderedCholesky, BorderedSpd};
use std::ops::Range;

/// A step's factorised iteration matrix and the committed state's
/// right-hand side (the matrix's active rows are the step's window), for
/// the global Newton iterations.
pub(super) struct StepCache {
    pub(super) step: u64,
    a: BorderedCholesky,
    /// The predictor the tangent was taken at: the step's first iterate.
    start: Option<Vec<f64>>,
    /// Where `a`'s nonlinear part was taken (for the residual's update).
    tangent: Tangent,
    rhs_t: Vec<f64>,
    rhs_b: Vec<f64>,
}

/// Where an iteration matrix's nonlinear part was taken: the iterate (its
/// cubic springs' tangents follow from it) and each wheel's contact
/// stiffness as added (N/m; 0 for a prescribed force).
pub(super) struct Tangent {
    at: Vec<f64>,
    wheel_k: Vec<f64>,
}

/// A solve's answer, committed by `commit`.
pub(super) struct Solved {
    pub step: u64,
    pub answer: Answer,
    pub wheels: Vec<WheelState>,
    pub forces: Vec<f64>,
}

pub(super) enum Answer {
    /// The displacements (rows outside the window `rows`: committed).
    Full { u: Vec<f64>, rows: Range<usize> },
    /// The contact loads c of u = u_r + A⁻¹ L c (contact_space.rs).
    Contacts(Vec<f64>),
}

impl TrackBridge {
    /// Newmark right-hand side of the committed state:
    /// M(a0 u + a2 v + a3 a) + C(a1 u + a4 v + a5 a), exact on `rows`.
    pub(super) fn committed_rhs(&self, rows: &Range<usize>) -> (Vec<f64>, Vec<f64>) {
        let (n, m) = (self.n, self.m);
        let c = &self.coeffs;
        let st = &self.committed;
        // The products read the rows within a half-bandwidth of the window,
        // the border rows and the modes. Only these entries are read: the
        // rest may hold a buffer's old values.
        let (mut xm, mut xc) = (self.buffers.stale(n + m), self.buffers.stale(n + m));
        for r in [self.near(rows), self.j_lin.border_rows(), n..n + m] {
            let (u, v, a) = (&st.u[r.clone()], &st.v[r.clone()], &st.a[r.clone()]);
            simd::combine3([c.a0, c.a2, c.a3], u, v, a, &mut xm[r.clone()]);
            simd::combine3([c.a1, c.a4, c.a5], u, v, a, &mut xc[r]);
        }
        let mut rb = vec![0.0; m];
        let mut rt = self.buffers.stale(n);
        match &self.mass_rows {
            Some(band) => {
                // Summed onto zero on `rows` (no zeroing pass over them);
                // zeroed where only the border adds.
                let b = self.j_lin.border_rows();
                for r in [b.start..b.end.min(rows.start), b.start.max(rows.end)..b.end] {
                    if r.start < r.end {
                        rt[r].iter_mut().for_each(|x| *x = 0.0);
                    }
                }
                band.assign_rows(&xm[..n], &mut rt, rows.clone());
                self.mass
                    .mul_add_border(&xm[..n], &xm[n..], &mut rt, &mut rb);
            }
            None => {
                rt = self.product_buffer(rows);
                self.mass
                    .mul_add_rows(&xm[..n], &xm[n..], &mut rt, &mut rb, rows.clone())
            }
        }
        // The damping's band is pads and ballast only: by its non-zeros.
        self.damp_rows.mul_add_rows(&xc, &mut rt, rows.clone());
        self.damp
            .mul_add_border(&xc[..n], &xc[n..], &mut rt, &mut rb);
        self.buffers.recycle(xm);
        self.buffers.recycle(xc);
        (rt, rb)
    }

    /// An n-long buffer for a product exact on the rows `rows`: zero where
    /// a band or border product adds (`rows` and a half-bandwidth around
    /// them, the border rows), a recycled buffer's values elsewhere.
    fn product_buffer(&self, rows: &Range<usize>) -> Vec<f64> {
        let mut y = self.buffers.stale(self.n);
        for r in [self.near(rows), self.j_lin.border_rows()] {
            y[r].iter_mut().for_each(|x| *x = 0.0);
        }
        y
    }

    /// The banded rows within a half-bandwidth of `rows` (what a band
    /// product exact on `rows` reads and writes).
    fn near(&self, rows: &Range<usize>) -> Range<usize> {
        let hw = self.j_lin.band.half_bandwidth();
        rows.start.saturating_sub(hw)..(rows.end + hw).min(self.n)
    }

    /// The tangent at iterate `u`: cubic springs and contacts at their
    /// deformation there. With `floor`, a wheel out of contact still gets a
    /// tenth of its static contact stiffness, so that a returning contact
    /// converges (the residual is always the exact one).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn tangent_at(
        &self,
        mut a: BorderedSpd,
        u: &[f64],
        locs: &[Location],
        wheels: &[WheelState],
        rough: &[f64],
        floor: bool,
        rows: &Range<usize>,
    ) -> Result<(BorderedCholesky, Tangent), TrackError> {
        a.copy_active_from(&self.j_lin, rows.clone());
        self.cubic.add(self.n, u, None, Some(&mut a), rows);
        let (t, b) = u.split_at(self.n);
        let mut wheel_k = vec![0.0; wheels.len()];
        for (j, (l, w)) in locs.iter().zip(wheels).enumerate() {
            if w.prescribed_force_n.is_some() {
                continue;
            }
            let (_, k) = self.wheel_contact(j, w, l.value(t, b), rough[j])?;
            let k_min = if floor {
                0.15 * self.hertz * (self.committed.forces[j].max(1.0) / self.hertz).powf(1.0 / 3.0)
            } else {
                0.0
            };
            wheel_k[j] = k.max(k_min);
            l.add_outer(wheel_k[j], &mut a);
        }
        let tangent = Tangent {
            at: self.buffers.copy_of(u),
            wheel_k,
        };
        Ok((a.factor().map_err(TrackError::Solver)?, tangent))
    }

    /// Contact force of wheel j (N) with the surface under it at `s` (m).
    pub(super) fn force(
        &self,
        j: usize,
        w: &WheelState,
        s: f64,
        rough: f64,
    ) -> Result<f64, TrackError> {
        Ok(self.force_and_tangent(j, w, s, rough)?.0)
    }

    /// The force (N) and its stiffness against the surface (N/m; 0 for a
    /// prescribed force).
    pub(super) fn force_and_tangent(
        &self,
        j: usize,
        w: &WheelState,
        s: f64,
        rough: f64,
    ) -> Result<(f64, f64), TrackError> {
        match w.prescribed_force_n {
            Some(f) => Ok((f, 0.0)),
            None => self.wheel_contact(j, w, s, rough),
        }
    }

    /// Solve step n+1 for these wheel states; returns the contact forces (N).
    /// Does not commit.
    pub fn solve(&mut self, wheels: &[WheelState]) -> Result<Vec<f64>, TrackError> {
        if wheels.len() != self.y0.len() {
            return Err(TrackError::WheelCount {
                expected: self.y0.len(),
                got: wheels.len(),
            });
        }
        for (j, w) in wheels.iter().enumerate() {
            let bad = [w.x_m, w.w_m, w.v_ms, w.prescribed_force_n.unwrap_or(0.0)];
            if let Some(v) = bad.iter().find(|v| !v.is_finite()) {
                return Err(TrackError::NonFinite {
                    wheel: j,
                    value: *v,
                });
            }
        }
        let step = self.committed.step + 1;
        // A step's requests put the wheels at the same places: where they
        // act and the roughness under them are looked up once.
        let same = |xs: &[f64]| xs.iter().copied().eq(wheels.iter().map(|w| w.x_m));
        let (xs, locs, rough) = match self.places.take() {
            Some((xs, locs, rough)) if same(&xs) => (xs, locs, rough),
            // Elsewhere: looked up into the last places' storage.
            old => {
                let (mut xs, mut locs, mut rough) = old.unwrap_or_default();
                xs.clear();
                xs.extend(wheels.iter().map(|w| w.x_m));
                locs.resize_with(wheels.len(), Location::default);
                for (l, w) in locs.iter_mut().zip(wheels) {
                    self.locate(w.x_m, l)?;
                }
                rough.clear();
                rough.extend(wheels.iter().map(|w| self.profile.at(w.x_m)));
                (xs, locs, rough)
            }
        };
        // A track's contact problem is solved on the contact forces (not
        // so with wheels on the beam): the linear track's alone, the
        // nonlinear track's with its springs' remainder iterated.
        let on_contacts = self.contact_newton
            && locs
                .iter()
                .all(|l| l.bottom.is_empty() && !l.top.is_empty());
        let solved = match (on_contacts, self.cubic.is_empty()) {
            (true, true) => self.solve_on_contacts(step, wheels, &locs, &rough),
            (true, false) => self.solve_on_contacts_cubic(step, wheels, &locs, &rough),
            (false, _) => self.solve_global(step, wheels, &locs, &rough),
        };
        let solved = solved?;
        self.places = Some((xs, locs, rough));
        self.solves += 1;
        let forces = solved.forces.clone();
        self.pending = Some(solved);
        Ok(forces)
    }

    /// The step's iteration matrix and right-hand side, built at its first
    /// request.
    fn step_cache(
        &mut self,
        step: u64,
        wheels: &[WheelState],
        locs: &[Location],
        rough: &[f64],
    ) -> Result<StepCache, TrackError> {
        match self.cache.take() {
            Some(c) if c.step == step => Ok(c),
            old => {
                // The step's first request fixes its window (a later one's
                // wheels are at the same x, give or take the vehicle's answer).
                let rows = self.window(wheels);
                // Reuse the last step's matrix storage: only the window is copied.
                let storage = match old {
                    Some(c) => {
                        self.buffers.recycle(c.rhs_t);
                        self.buffers.recycle(c.tangent.at);
                        c.a.into_storage()
                    }
                    None => self.j_lin.clone(),
                };
                // Modified Newton's matrix: the tangent at the first iterate
                // (with the floor on a lost contact's stiffness).
                let start = self.predictor(&rows);
                let (a, tangent) =
                    self.tangent_at(storage, &start, locs, wheels, rough, true, &rows)?;
                let (rhs_t, rhs_b) = self.committed_rhs(&rows);
                Ok(StepCache {
                    step,
                    a,
                    start: Some(start),
                    tangent,
                    rhs_t,
                    rhs_b,
                })
            }
        }
    }

    /// The global iterations' first iterate: u + Δt·v on the solved rows
    /// `rows` (the rest keep their committed displacement). Not the
    /// constant-acceleration predictor: the rail's acceleration carries its
    /// high-frequency ringing, and the tangent taken there contracted a
    /// nonlinear-track step's error by only ~0.03 an iteration against
    /// ~0.004 at u + Δt·v (docs/performance.md, 2026-12-21).
    pub(super) fn predictor(&self, rows: &Range<usize>) -> Vec<f64> {
        let (dt, st) = (self.coeffs.dt, &self.committed);
        let mut u = self.buffers.copy_of(&st.u);
        for i in self.solved(rows) {
            u[i] = st.u[i] + dt * st.v[i];
        }
        u
    }

    /// Unknown i of the constant-acceleration predictor (the contact-space
    /// path's start).
    pub(super) fn predicted(&self, i: usize) -> f64 {
        let (dt, st) = (self.coeffs.dt, &self.committed);
        st.u[i] + dt * st.v[i] + 0.5 * dt * dt * st.a[i]
    }

    /// One global Newton iteration with the factor `a`: u += A⁻¹ R(u); the
    /// forces at the start into `forces`; returns the increment (kept for
    /// the next iteration) and its and u's size (m; modes by their midspan
    /// deflection). R(u) is the full residual at a solve's first iteration;
    /// after a step δ solved with a matrix A = J + T (J linear, T the
    /// springs' and contacts' tangents at `last.2`), A δ = R(u − δ) gives
    /// R(u) = T δ − (f(u) − f(u − δ)): the springs' and the contacts' shares
    /// alone, with no product of the window's band (docs/performance.md).
    #[allow(clippy::too_many_arguments)]
    fn global_iteration(
        &self,
        cache: &StepCache,
        a: &BorderedCholesky,
        u: &mut [f64],
        locs: &[Location],
        wheels: &[WheelState],
        rough: &[f64],
        forces: &mut [f64],
        last: Option<(&[f64], &[f64], &Tangent)>,
    ) -> Result<(Vec<f64>, Vec<f64>, f64, f64), TrackError> {
        let (n, m) = (self.n, self.m);
        let rows = cache.a.active();
        let (t, b) = u.split_at(n);
        // Only the window's rows are read back: the rest of rt may hold a
        // recycled buffer's values.
        let mut rt = self.buffers.stale(n);
        let rb = match last {
            Some((dt, db, tan)) => {
                rt[rows.clone()].iter_mut().for_each(|x| *x = 0.0);
                let mut rb = vec![0.0; m];
                for (j, (l, w)) in locs.iter().zip(wheels).enumerate() {
                    let f = self.force(j, w, l.value(t, b), rough[j])?;
                    let step = l.value(dt, db);
                    l.add(tan.wheel_k[j] * step + (f - forces[j]), &mut rt, &mut rb);
                    forces[j] = f;
                }
                self.cubic
                    .add_step_residual(n, u, dt, db, &tan.at, &mut rt, &mut rb, &rows);
                rb
            }
            None => {
                let mut rb = cache.rhs_b.clone();
                rt[rows.clone()].copy_from_slice(&cache.rhs_t[rows.clone()]);
                for (j, (l, w)) in locs.iter().zip(wheels).enumerate() {
                    let f = self.force(j, w, l.value(t, b), rough[j])?;
                    forces[j] = f;
                    l.add(f, &mut rt, &mut rb);
                }
                let (mut jt, mut jb) = (self.product_buffer(&rows), vec![0.0; m]);
                self.j_lin
                    .mul_add_rows(t, b, &mut jt, &mut jb, rows.clone());
                self.cubic.add(n, u, Some((&mut jt, &mut jb)), None, &rows);
                for i in rows.clone() {
                    rt[i] -= jt[i];
                }
                for j in 0..m {
                    rb[j] -= jb[j];
                }
                self.buffers.recycle(jt);
                rb
            }
        };
        let mut rb = rb;
        a.solve_active_in_place(&mut rt, &mut rb);
        for (x, d) in u[rows.clone()].iter_mut().zip(&rt[rows.clone()]) {
            *x += d;
        }
        let mut inc = largest_magnitude(&rt[rows.clone()]);
        let mut umax = largest_magnitude(&u[rows]);
        // Modal coordinates are not lengths: measure them by their
        // largest deflection on the bridge (≈ midspan).
        for j in 0..m {
            u[n + j] += rb[j];
            let scale = self.mode_scale(j);
            inc = inc.max((rb[j] * scale).abs());
            umax = umax.max((u[n + j] * scale).abs());
        }
        Ok((rt, rb, inc, umax))
    }

    /// Mode j's largest deflection on the bridge (≈ midspan, m per unit).
    pub(super) fn mode_scale(&self, j: usize) -> f64 {
        self.midspan.get(j).copied().unwrap_or(1.0).abs().max(1e-12)
    }

    pub(super) fn count_iterations(&mut self, iterations: usize) {
        self.newton_iterations_max = self.newton_iterations_max.max(iterations);
        self.newton_iterations_total += iterations as u64;
    }

    /// Modified Newton with the step's matrix over the whole window; if it
    /// stalls (a contact opening or closing), refactor at the current
    /// iterate: full Newton.
    fn solve_global(
        &mut self,
        step: u64,
        wheels: &[WheelState],
        locs: &[Location],
        rough: &[f64],
    ) -> Result<Solved, TrackError> {
        let mut cache = self.step_cache(step, wheels, locs, rough)?;
        let rows = cache.a.active();
        // Start from the last solve of this step (a coupling iteration
        // changes the wheels little), else from the predictor.
        let mut u = match self.pending.take() {
            Some(Solved {
                step: s,
                answer: Answer::Full { u, .. },
                ..
            }) if s == step => u,
            _ => match cache.start.take() {
                Some(u) => u,
                None => self.predictor(&rows),
            },
        };
        let solved = self.global_newton(&cache, step, wheels, locs, rough, &mut u);
        self.cache = Some(cache);
        solved?;
        let (t, b) = u.split_at(self.n);
        let forces = locs
            .iter()
            .zip(wheels)
            .enumerate()
            .map(|(j, (l, w))| self.force(j, w, l.value(t, b), rough[j]))
            .collect::<Result<_, _>>()?;
        Ok(Solved {
            step,
            answer: Answer::Full { u, rows },
            wheels: wheels.to_vec(),
            forces,
        })
    }

    /// The iterations of `solve_global` from u: modified Newton, the tangent
    /// refreshed at the iterate when the observed contraction says the kept
    /// one would take more iterations than a refresh costs.
    fn global_newton(
        &mut self,
        cache: &StepCache,
        step: u64,
        wheels: &[WheelState],
        locs: &[Location],
        rough: &[f64],
        u: &mut [f64],
    ) -> Result<(), TrackError> {
        let rows = cache.a.active();
        let mut spare = self.refresh_storage.take();
        let mut refreshed: Option<(BorderedCholesky, Tangent)> = None;
        let mut forces = vec![0.0; wheels.len()];
        let mut iterations = 0;
        let mut last_inc = None;
        // The last increment, and whether the refreshed matrix solved it
        // (else the step's); `retired`: that matrix's tangent when a
        // refresh has replaced it since.
        let mut last: Option<(Vec<f64>, Vec<f64>, bool)> = None;
        let mut retired: Option<Tangent> = None;
        loop {
            iterations += 1;
            let a = refreshed.as_ref().map(|r| &r.0).unwrap_or(&cache.a);
            let last_step = last.as_ref().map(|(dt, db, by_refreshed)| {
                let tan = match *by_refreshed {
                    false => &cache.tangent,
                    true => retired
                        .as_ref()
                        .or(refreshed.as_ref().map(|r| &r.1))
                        .expect("a refreshed matrix solved the last step"),
                };
                (dt.as_slice(), db.as_slice(), tan)
            });
            let (dt, db, inc, umax) =
                self.global_iteration(cache, a, u, locs, wheels, rough, &mut forces, last_step)?;
            if let Some((old, _, _)) = last.replace((dt, db, refreshed.is_some())) {
                self.buffers.recycle(old);
            }
            if let Some(t) = retired.take() {
                self.buffers.recycle(t.at);
            }
            let goal = self.newton_tol * umax.max(1e-3);
            if inc <= goal {
                break;
            }
            if iterations >= self.newton_max {
                return Err(TrackError::NotConverged { step, iterations });
            }
            if refresh_due(last_inc.replace(inc), inc, goal) {
                let storage = match refreshed.take() {
                    Some((f, t)) => {
                        retired = Some(t);
                        f.into_storage()
                    }
                    None => spare.take().unwrap_or_else(|| self.j_lin.clone()),
                };
                refreshed = Some(self.tangent_at(storage, u, locs, wheels, rough, false, &rows)?);
            }
        }
        if let Some((old, _, _)) = last {
            self.buffers.recycle(old);
        }
        self.refresh_storage = refreshed
            .map(|(f, t)| {
                self.buffers.recycle(t.at);
                f.into_storage()
            })
            .or(spare);
        self.count_iterations(iterations);
        Ok(())
    }
}

/// max |x| over `x`, NaN if any entry is (a non-finite iterate must not
/// pass for converged).
fn largest_magnitude(x: &[f64]) -> f64 {
    largest_by(x.len(), |i| x[i])
}

/// max |x(i)| over i < len, NaN if any is. Four running maxima side by
/// side: the comparison chain of one (f64::max's) cost ~9 % of a
/// nonlinear-track step; a maximum does not round, so the order does not
/// change the result.
#[inline(always)]
pub(super) fn largest_by(len: usize, x: impl Fn(usize) -> f64) -> f64 {
    let mut m = [0.0f64; 4];
    let mut nan = false;
    let whole = len / 4 * 4;
    for c in (0..whole).step_by(4) {
        for k in 0..4 {
            let a = x(c + k).abs();
            nan |= a.is_nan();
            m[k] = if a > m[k] { a } else { m[k] };
        }
    }
    for a in (whole..len).map(|i| x(i).abs()) {
        nan |= a.is_nan();
        m[0] = if a > m[0] { a } else { m[0] };
    }
    if nan {
        return f64::NAN;
    }
    m.into_iter().fold(0.0, |a, b| if b > a { b } else { a })
}

/// Whether modified Newton should refresh its tangent after an iteration
/// whose increment was `inc` (the one before: `last`) against the goal:
/// when the kept tangent's contraction inc/last would need more than four
/// further iterations (a refresh costs about two iterations' time — the
/// window's tangent assembled and factored — and leaves two: the quadratic
/// step and the check). Not before a contraction has been seen. Measured on
/// the nonlinear track's default crossing (bench, alternated four times):
/// thresholds of 2, 3, 4, 5, 6 and 8 iterations gave 1.13, 0.56, 0.26,
/// ~0.15, ~0.1 and ~0.05 refreshes and 5.5-7.0 iterations a step, the
/// time flat from 4 to 8 and ~8 % more at 2 (a refresh every third
/// iteration, as before: 2 refreshes and 6.3 iterations).
pub(super) fn refresh_due(last: Option<f64>, inc: f64, goal: f64) -> bool {
    let Some(last) = last else {
        return false;
    };
    let rate = inc / last;
    if rate.is_nan() || rate >= 1.0 {
        return true;
    }
    // Iterations left at this rate: rate^k · inc ≤ goal.
    let left = (goal / inc).ln() / rate.ln();
    left > 4.0
}

#[cfg(test)]
mod tests {
    use super::{largest_magnitude, refresh_due};

    #[test]
    fn the_largest_magnitude_is_exact_and_keeps_a_nan() {
        let x: Vec<f64> = (0..11)
            .map(|i| ((i * 7 % 11) as f64 - 5.0) * 0.25)
            .collect();
        let want = x.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        assert_eq!(largest_magnitude(&x), want);
        assert_eq!(largest_magnitude(&x[..3]), 1.25);
        assert_eq!(largest_magnitude(&[]), 0.0);
        let mut y = x.clone();
        y[9] = f64::NAN;
        assert!(largest_magnitude(&y).is_nan());
    }

    #[test]
    fn the_tangent_is_refreshed_when_its_contraction_needs_more_than_four_iterations() {
        // No contraction seen yet: keep the step's matrix.
        assert!(!refresh_due(None, 1e-2, 1e-8));
        // 1e-5 at a contraction of 0.03: 3e-7, 9e-9 — two more, no refresh.
        assert!(!refresh_due(Some(1e-5 / 0.03), 1e-5, 1e-8));
        // At 0.1, three more: still cheaper than a refresh.
        assert!(!refresh_due(Some(1e-4), 1e-5, 1e-8));
        // At 0.3 it would take six more: refresh.
        assert!(refresh_due(Some(1e-5 / 0.3), 1e-5, 1e-8));
        // Diverging or undefined: refresh.
        assert!(refresh_due(Some(1e-5), 2e-5, 1e-8));
        assert!(refresh_due(Some(0.0), 0.0, 1e-8));
    }
}
