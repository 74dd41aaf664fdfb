//! The assembled track-bridge subsystem: lumped rail (Timoshenko elements)
//! on pads, sleepers and ballast, the ballast on rigid ground or on the
//! bridge's modes, and Hertz contact under each wheel.
//!
//! Unknowns: the rail and sleeper DOFs (banded, numbered along the track)
//! and the bridge's modal coordinates (the border). A step solves the Newmark
//! equations with Newton iterations on the nonlinear contact (and cubic pad
//! and ballast). Within a step, the iteration matrix is factorised once (at
//! the first request) and later requests start from the previous answer: a
//! solve depends on the committed state and the requests of the step so
//! far. The master's sequence of requests is deterministic, so a run, its
//! distributed twin and a replay give the same bits.

use crate::bridge::BridgeModes;
use crate::irregularity::Profile;
use crate::rail::{BeamSection, Element};
use crate::TrackError;
use railcosim_coupling::{TrackReport, WheelState};
use railcosim_dynamics::{BorderedSpd, Newmark, NewmarkCoeffs};
use railcosim_scenario::{Scenario, TrackModel};
use std::ops::Range;

/// Modified-Newton iterations before the matrix is refreshed at the iterate
/// (then full Newton). The contact forces swing from step to step on a rough
/// rail, so the step's first tangent contracts the error by only ~0.03-0.1 per
/// iteration; one refresh after 3 cuts a step's first solve from 9.3 to ~6
/// iterations on the default crossing (docs/performance.md).
const NEWTON_REFRESH: usize = 3;

/// Where a wheel acts: weights on the banded DOFs and on the modes.
#[derive(Debug, Clone, PartialEq)]
pub struct Location {
    pub top: Vec<(usize, f64)>,
    pub bottom: Vec<f64>,
}

impl Location {
    fn value(&self, top: &[f64], bottom: &[f64]) -> f64 {
        let a: f64 = self.top.iter().map(|&(i, w)| w * top[i]).sum();
        let b: f64 = self.bottom.iter().zip(bottom).map(|(w, q)| w * q).sum();
        a + b
    }
    fn add(&self, f: f64, top: &mut [f64], bottom: &mut [f64]) {
        for &(i, w) in &self.top {
            top[i] += w * f;
        }
        for (b, w) in bottom.iter_mut().zip(&self.bottom) {
            *b += w * f;
        }
    }
    /// k·l·lᵀ into the bordered matrix.
    fn add_outer(&self, k: f64, a: &mut BorderedSpd) {
        for &(i, wi) in &self.top {
            for &(j, wj) in &self.top {
                if j <= i {
                    a.band.add(i, j, k * wi * wj);
                }
            }
            for (c, wc) in self.bottom.iter().enumerate() {
                a.border[(i, c)] += k * wi * wc;
            }
        }
        for (c, wc) in self.bottom.iter().enumerate() {
            for (d, wd) in self.bottom.iter().enumerate() {
                a.corner[(c, d)] += k * wc * wd;
            }
        }
    }
}

/// One cubic spring (pad or ballast): Δ = lᵀu, extra force K₃Δ³ over its linear part.
#[derive(Debug, Clone, PartialEq)]
struct Cubic {
    loc: Location,
    k3: f64,
    /// Its first banded row: it is solved when that row is active.
    row: usize,
}

impl Cubic {
    /// Acts on the solved unknowns: its rows are active, or it stands on the
    /// bridge (whose modes are always solved).
    fn active(&self, rows: &Range<usize>) -> bool {
        rows.contains(&self.row) || !self.loc.bottom.is_empty()
    }
}

/// Committed state.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackState {
    pub step: u64,
    pub u: Vec<f64>,
    pub v: Vec<f64>,
    pub a: Vec<f64>,
    /// Wheel states the step was solved for.
    pub wheels: Vec<WheelState>,
    pub forces: Vec<f64>,
}

/// The track-bridge model and its committed state.
pub struct TrackBridge {
    n: usize,
    m: usize,
    coeffs: NewmarkCoeffs,
    /// a0·M + a1·C + K of the linear parts (unfactored).
    j_lin: BorderedSpd,
    k_lin: BorderedSpd,
    mass: BorderedSpd,
    damp: BorderedSpd,
    cubic: Vec<Cubic>,
    pub bridge: Option<BridgeModes>,
    pub profile: Profile,
    /// Rail nodes (m); empty without track.
    node_x: Vec<f64>,
    element: Option<Element>,
    dof_w: Vec<usize>,
    dof_t: Vec<usize>,
    /// n_c · C_H (N/m^1.5)
    hertz: f64,
    /// Wheel reference heights: wheel position = y0 + w_w (m).
    y0: Vec<f64>,
    newton_max: usize,
    newton_tol: f64,
    /// Use the wheels' reported step compliance (coupling.wheel_compliance).
    use_compliance: bool,
    /// Moving window: rail within this distance of the outermost wheels is
    /// solved, the rest held at rest (run.moving_window); None: all of it.
    window_margin_m: Option<f64>,
    midspan: Vec<f64>,
    pub committed: TrackState,
    pending: Option<TrackState>,
    /// (step, factorised iteration matrix, rhs of the committed state); the
    /// matrix's active rows are the step's window.
    cache: Option<(u64, BorderedSpd, Vec<f64>, Vec<f64>)>,
    /// Storage for a refreshed tangent (its contents never outlive a solve).
    refresh_storage: Option<BorderedSpd>,
    in_contact: Vec<bool>,
    pub contact_loss_events: u64,
    pub newton_iterations_max: usize,
    /// Solves and Newton iterations so far (for benchmarks).
    pub solves: u64,
    pub newton_iterations_total: u64,
}

/// The scenario's irregularity profile over the modelled rail (with the
/// fade-in ramp at the start): what the wheels roll over.
pub fn irregularity_profile(s: &Scenario) -> Profile {
    let (x_start, x_end) = s.rail_extent_m();
    Profile::generate(
        s.track.irregularity,
        &s.track.psd,
        s.track.seed,
        x_start - 1.0,
        x_end + 1.0,
    )
    .with_ramp(s.front_axle_start_m(), s.track.psd.ramp_m)
}

impl TrackBridge {
    /// Build from a scenario, with the wheels' initial states (step 0) and
    /// their static forces: the track starts in static equilibrium under them.
    pub fn new(
        s: &Scenario,
        wheels: &[WheelState],
        static_forces: &[f64],
    ) -> Result<TrackBridge, TrackError> {
        let bridge = BridgeModes::new(&s.bridge);
        let m = bridge.as_ref().map(|b| b.count()).unwrap_or(0);
        let (x_start, x_end) = s.rail_extent_m();
        let profile = irregularity_profile(s);
        let scheme = Newmark {
            beta: s.integration.newmark_beta,
            gamma: s.integration.newmark_gamma,
        };
        let coeffs = scheme.coeffs(s.run.dt_s);
        let lb = s.bridge.length_m;
        let on_bridge = |x: f64| bridge.is_some() && (0.0..=lb).contains(&x);

        // Geometry: sleepers at (i + ½)·spacing, `epb` elements per bay.
        let mut node_x = Vec::new();
        let mut sleeper_of_node = Vec::new();
        let (mut dof_w, mut dof_t) = (Vec::new(), Vec::new());
        let mut sleeper_dofs = Vec::new();
        let mut n = 0usize;
        let mut element = None;
        if s.track.present {
            let sp = s.track.support.sleeper_spacing_m;
            let epb = s.track.elements_per_bay;
            let i0 = (x_start / sp - 0.5).floor() as i64;
            let i1 = (x_end / sp - 0.5).ceil() as i64;
            let nodes = ((i1 - i0) as usize) * epb + 1;
            for k in 0..nodes {
                let x = (i0 as f64 + 0.5) * sp + k as f64 * sp / epb as f64;
                node_x.push(x);
                dof_w.push(n);
                dof_t.push(n + 1);
                n += 2;
                if k % epb == 0 {
                    sleeper_of_node.push(Some(n));
                    sleeper_dofs.push((k, n, x));
                    n += 1;
                } else {
                    sleeper_of_node.push(None);
                }
            }
            let sec = BeamSection::of(&s.track.rail, s.track.rails as f64);
            element = Some(Element::new(sec, sp / epb as f64));
        }
        // Half-bandwidth: a rail element couples (w,ψ) of two nodes with a
        // sleeper DOF possibly between them.
        let hw = if s.track.present { 4 } else { 0 };
        // Rows that can couple to the bridge: from the first sleeper on it.
        let border_start = sleeper_dofs
            .iter()
            .find(|(_, _, x)| on_bridge(*x))
            .map(|(k, _, _)| dof_w[*k])
            .unwrap_or(n);
        let border_end = sleeper_dofs
            .iter()
            .rev()
            .find(|(_, _, x)| on_bridge(*x))
            .map(|(_, ds, _)| ds + 1)
            .unwrap_or(n);
        let new_mat = || {
            let mut a = BorderedSpd::zeros(n, hw, m);
            a.border_start = border_start;
            a.border_end = border_end;
            a
        };
        let (mut mass, mut damp, mut stiff) = (new_mat(), new_mat(), new_mat());
        let mut cubic = Vec::new();

        if let Some(el) = element {
            let (ke, me) = (el.stiffness(), el.mass());
            for k in 0..node_x.len() - 1 {
                let d = [dof_w[k], dof_t[k], dof_w[k + 1], dof_t[k + 1]];
                for i in 0..4 {
                    for j in 0..4 {
                        if d[j] <= d[i] {
                            stiff.band.add(d[i], d[j], ke[i][j]);
                            mass.band.add(d[i], d[j], me[i][j]);
                        }
                    }
                }
            }
            let rs = s.track.rails as f64;
            let sup = &s.track.support;
            let nonlinear = s.track.model == TrackModel::Nonlinear;
            let (kp, kb) = if nonlinear {
                (
                    sup.pad_linear_stiffness_n_per_m,
                    sup.ballast_linear_stiffness_n_per_m,
                )
            } else {
                (sup.pad_stiffness_n_per_m, sup.ballast_stiffness_n_per_m)
            };
            for &(k, ds, x) in &sleeper_dofs {
                mass.band.add(ds, ds, rs * sup.sleeper_mass_kg);
                let pad = Location {
                    top: vec![(dof_w[k], 1.0), (ds, -1.0)],
                    bottom: vec![],
                };
                pad.add_outer(rs * kp, &mut stiff);
                pad.add_outer(rs * sup.pad_damping_ns_per_m, &mut damp);
                let ballast = Location {
                    top: vec![(ds, 1.0)],
                    bottom: match (&bridge, on_bridge(x)) {
                        (Some(b), true) => b.deflections(x).iter().map(|p| -p).collect(),
                        _ => vec![],
                    },
                };
                ballast.add_outer(rs * kb, &mut stiff);
                ballast.add_outer(rs * sup.ballast_damping_ns_per_m, &mut damp);
                if nonlinear {
                    cubic.push(Cubic {
                        loc: pad,
                        k3: rs * sup.pad_cubic_stiffness_n_per_m3,
                        row: dof_w[k],
                    });
                    cubic.push(Cubic {
                        loc: ballast,
                        k3: rs * sup.ballast_cubic_stiffness_n_per_m3,
                        row: ds,
                    });
                }
            }
        }
        if let Some(b) = &bridge {
            for j in 0..m {
                mass.corner[(j, j)] += 1.0;
                stiff.corner[(j, j)] += b.omega[j] * b.omega[j];
                damp.corner[(j, j)] += 2.0 * b.zeta[j] * b.omega[j];
            }
        }
        let mut j_lin = stiff.clone();
        axpy_bordered(coeffs.a0, &mass, &mut j_lin);
        axpy_bordered(coeffs.a1, &damp, &mut j_lin);

        let midspan = bridge
            .as_ref()
            .map(|b| b.deflections(lb / 2.0))
            .unwrap_or_default();
        let nw = wheels.len();
        let mut tb = TrackBridge {
            n,
            m,
            coeffs,
            j_lin,
            k_lin: stiff,
            mass,
            damp,
            cubic,
            bridge,
            profile,
            node_x,
            element,
            dof_w,
            dof_t,
            hertz: s.contact.contacts_per_wheelset as f64 * s.contact.hertz_constant_n_per_m1_5,
            y0: vec![0.0; nw],
            newton_max: s.integration.newton_max_iterations,
            use_compliance: s.coupling.wheel_compliance,
            window_margin_m: s.run.moving_window.then_some(s.run.rail_margin_m),
            newton_tol: s.integration.newton_tolerance,
            midspan,
            committed: TrackState {
                step: 0,
                u: vec![0.0; n + m],
                v: vec![0.0; n + m],
                a: vec![0.0; n + m],
                wheels: wheels.to_vec(),
                forces: static_forces.to_vec(),
            },
            pending: None,
            cache: None,
            refresh_storage: None,
            in_contact: vec![true; nw],
            contact_loss_events: 0,
            newton_iterations_max: 0,
            solves: 0,
            newton_iterations_total: 0,
        };
        tb.static_equilibrium(wheels, static_forces)?;
        Ok(tb)
    }

    pub fn dofs(&self) -> (usize, usize) {
        (self.n, self.m)
    }

    pub fn rail_nodes(&self) -> &[f64] {
        &self.node_x
    }

    /// Where the running surface under x is: the rail (track present), the
    /// bridge beam (no track, on the bridge) or rigid ground.
    pub fn location(&self, x: f64) -> Result<Location, TrackError> {
        if let Some(el) = &self.element {
            let x0 = self.node_x[0];
            let last = self.node_x.len() - 1;
            let s = (x - x0) / el.l;
            if !(0.0..=last as f64).contains(&s) {
                return Err(TrackError::OffRail {
                    x_m: x,
                    start_m: x0,
                    end_m: self.node_x[last],
                });
            }
            let k = (s.floor() as usize).min(last - 1);
            let xi = s - k as f64;
            let nsh = el.shape(xi);
            return Ok(Location {
                top: vec![
                    (self.dof_w[k], nsh[0]),
                    (self.dof_t[k], nsh[1]),
                    (self.dof_w[k + 1], nsh[2]),
                    (self.dof_t[k + 1], nsh[3]),
                ],
                bottom: vec![],
            });
        }
        Ok(Location {
            top: vec![],
            bottom: self
                .bridge
                .as_ref()
                .map(|b| b.deflections(x))
                .unwrap_or_default(),
        })
    }

    /// Rail-surface deflection at x of the committed state (m).
    pub fn surface_deflection(&self, x: f64) -> Result<f64, TrackError> {
        let loc = self.location(x)?;
        let (t, b) = self.committed.u.split_at(self.n);
        Ok(loc.value(t, b))
    }

    fn contact_force(&self, delta: f64) -> (f64, f64) {
        if delta > 0.0 {
            let sq = delta.sqrt();
            (self.hertz * delta * sq, 1.5 * self.hertz * sq)
        } else {
            (0.0, 0.0)
        }
    }

    /// Contact force of wheel j (N) and its stiffness against the running
    /// surface, −dF/d(surface) (N/m), when the surface under it is at
    /// `surface` (m). With the wheel's step compliance c (≤ 0) the wheel is
    /// taken at w + c·(F − F_assumed): F = h(a + c·F) is solved per wheel, and
    /// the stiffness is the contact's in series with the wheel's, h'/(1 − c·h').
    fn wheel_contact(&self, j: usize, w: &WheelState, surface: f64, rough: f64) -> (f64, f64) {
        let c = if self.use_compliance {
            w.compliance_m_per_n.min(0.0)
        } else {
            0.0
        };
        let a = self.y0[j] + w.w_m - c * w.assumed_force_n - surface - rough;
        if c == 0.0 || a <= 0.0 {
            let (f, k) = self.contact_force(a);
            return (f, k);
        }
        // g(F) = F − h(a + cF) is increasing and concave: Newton from the right
        // (F = h(a), where g ≥ 0) converges monotonically.
        let mut f = self.contact_force(a).0;
        for _ in 0..60 {
            let (h, dh) = self.contact_force(a + c * f);
            let g = f - h;
            let step = g / (1.0 - c * dh);
            f -= step;
            if step.abs() <= 1e-13 * f.abs().max(1.0) {
                break;
            }
        }
        let f = f.max(0.0);
        let (_, dh) = self.contact_force(a + c * f);
        (f, dh / (1.0 - c * dh))
    }

    /// Static solve under the initial loads; fixes each wheel's reference
    /// height so that its contact carries the static force at step 0.
    fn static_equilibrium(
        &mut self,
        wheels: &[WheelState],
        forces: &[f64],
    ) -> Result<(), TrackError> {
        let (n, m) = (self.n, self.m);
        let locs: Vec<Location> = wheels
            .iter()
            .map(|w| self.location(w.x_m))
            .collect::<Result<_, _>>()?;
        let mut u = vec![0.0; n + m];
        for it in 0..self.newton_max {
            let (mut rt, mut rb) = (vec![0.0; n], vec![0.0; m]);
            for (l, &f) in locs.iter().zip(forces) {
                l.add(f, &mut rt, &mut rb);
            }
            let mut neg = (vec![0.0; n], vec![0.0; m]);
            self.k_lin.mul_add(&u[..n], &u[n..], &mut neg.0, &mut neg.1);
            let mut tan = self.k_lin.clone();
            self.add_cubic(&u, &mut neg.0, &mut neg.1, Some(&mut tan), &(0..n));
            for i in 0..n {
                rt[i] -= neg.0[i];
            }
            for j in 0..m {
                rb[j] -= neg.1[j];
            }
            tan.factor().map_err(TrackError::Solver)?;
            tan.solve_in_place(&mut rt, &mut rb);
            let mut inc: f64 = 0.0;
            for i in 0..n {
                u[i] += rt[i];
                inc = inc.max(rt[i].abs());
            }
            for j in 0..m {
                u[n + j] += rb[j];
                inc = inc
                    .max(rb[j].abs() * self.midspan.get(j).copied().unwrap_or(0.0).abs().max(1e-9));
            }
            let umax = u.iter().fold(0.0f64, |a, b| a.max(b.abs()));
            if inc <= self.newton_tol * umax.max(1e-3) {
                break;
            }
            if it + 1 == self.newton_max {
                return Err(TrackError::NotConverged {
                    step: 0,
                    iterations: it + 1,
                });
            }
        }
        self.committed.u = u;
        for (j, (w, l)) in wheels.iter().zip(&locs).enumerate() {
            let (t, b) = self.committed.u.split_at(n);
            let surf = l.value(t, b) + self.profile.at(w.x_m);
            let delta_static = (forces[j] / self.hertz).powf(2.0 / 3.0);
            self.y0[j] = delta_static + surf - w.w_m;
        }
        Ok(())
    }

    /// Banded rows solved in a step with these wheels: the rail nodes within
    /// the window margin of the outermost wheels and of a flexible bridge
    /// (whose rail moves with it whether a wheel is near or not), with their
    /// sleepers.
    fn window(&self, wheels: &[WheelState]) -> Range<usize> {
        let (Some(margin), Some(el)) = (self.window_margin_m, &self.element) else {
            return 0..self.n;
        };
        let bridge = self.bridge.as_ref().map(|b| (0.0, b.length_m));
        let (lo_x, hi_x) = wheels
            .iter()
            .map(|w| (w.x_m, w.x_m))
            .chain(bridge)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (l, h)| {
                (a.min(l), b.max(h))
            });
        if !lo_x.is_finite() || !hi_x.is_finite() {
            return 0..self.n;
        }
        let (x0, last) = (self.node_x[0], self.node_x.len() - 1);
        let k0 = (((lo_x - margin - x0) / el.l).ceil().max(0.0) as usize).min(last);
        let k1 = (((hi_x + margin - x0) / el.l).floor().max(0.0) as usize).min(last);
        let hi = if k1 < last {
            self.dof_w[k1 + 1]
        } else {
            self.n
        };
        self.dof_w[k0.min(k1)]..hi
    }

    /// The unknowns a step with the window `rows` solves: those rows and the
    /// bridge's modes.
    fn solved(&self, rows: &Range<usize>) -> impl Iterator<Item = usize> {
        rows.clone().chain(self.n..self.n + self.m)
    }

    /// Cubic spring forces (added to `ft`, `fb`) and tangents, of the springs
    /// acting on the solved rows `rows`.
    fn add_cubic(
        &self,
        u: &[f64],
        ft: &mut [f64],
        fb: &mut [f64],
        tan: Option<&mut BorderedSpd>,
        rows: &Range<usize>,
    ) {
        let (t, b) = u.split_at(self.n);
        let mut tan = tan;
        for c in self.cubic.iter().filter(|c| c.active(rows)) {
            let d = c.loc.value(t, b);
            c.loc.add(c.k3 * d * d * d, ft, fb);
            if let Some(a) = tan.as_deref_mut() {
                c.loc.add_outer(3.0 * c.k3 * d * d, a);
            }
        }
    }

    /// Newmark right-hand side of the committed state:
    /// M(a0 u + a2 v + a3 a) + C(a1 u + a4 v + a5 a), exact on `rows`.
    fn committed_rhs(&self, rows: &Range<usize>) -> (Vec<f64>, Vec<f64>) {
        let (n, m) = (self.n, self.m);
        let c = &self.coeffs;
        let st = &self.committed;
        // The products read the rows within a half-bandwidth of the window,
        // the border rows and the modes.
        let hw = self.j_lin.band.half_bandwidth();
        let near = rows.start.saturating_sub(hw)..(rows.end + hw).min(n);
        let (mut xm, mut xc) = (vec![0.0; n + m], vec![0.0; n + m]);
        for i in near.chain(self.j_lin.border_rows()).chain(n..n + m) {
            xm[i] = c.a0 * st.u[i] + c.a2 * st.v[i] + c.a3 * st.a[i];
            xc[i] = c.a1 * st.u[i] + c.a4 * st.v[i] + c.a5 * st.a[i];
        }
        let (mut rt, mut rb) = (vec![0.0; n], vec![0.0; m]);
        self.mass
            .mul_add_rows(&xm[..n], &xm[n..], &mut rt, &mut rb, rows.clone());
        self.damp
            .mul_add_rows(&xc[..n], &xc[n..], &mut rt, &mut rb, rows.clone());
        (rt, rb)
    }

    /// Iteration matrix of step n+1: the linear part, the cubic tangents at
    /// the committed state and each wheel's contact tangent at the
    /// compression of the step's first request (the committed surface under
    /// the requested wheel).
    fn iteration_matrix(
        &self,
        a: &mut BorderedSpd,
        locs: &[Location],
        wheels: &[WheelState],
        rough: &[f64],
        rows: &Range<usize>,
    ) -> Result<(), TrackError> {
        self.tangent_at(a, &self.committed.u, locs, wheels, rough, true, rows)
    }

    /// The tangent at iterate `u`: cubic springs and contacts at their
    /// deformation there. With `floor`, a wheel out of contact still gets a
    /// tenth of its static contact stiffness, so that a returning contact
    /// converges (the residual is always the exact one).
    #[allow(clippy::too_many_arguments)]
    fn tangent_at(
        &self,
        a: &mut BorderedSpd,
        u: &[f64],
        locs: &[Location],
        wheels: &[WheelState],
        rough: &[f64],
        floor: bool,
        rows: &Range<usize>,
    ) -> Result<(), TrackError> {
        a.copy_active_from(&self.j_lin, rows.clone());
        let (mut dt, mut db) = (vec![0.0; self.n], vec![0.0; self.m]);
        self.add_cubic(u, &mut dt, &mut db, Some(&mut *a), rows);
        let (t, b) = u.split_at(self.n);
        for (j, (l, w)) in locs.iter().zip(wheels).enumerate() {
            if w.prescribed_force_n.is_some() {
                continue;
            }
            let (_, k) = self.wheel_contact(j, w, l.value(t, b), rough[j]);
            let k_min = if floor {
                0.15 * self.hertz * (self.committed.forces[j].max(1.0) / self.hertz).powf(1.0 / 3.0)
            } else {
                0.0
            };
            l.add_outer(k.max(k_min), a);
        }
        a.factor().map_err(TrackError::Solver)
    }

    /// Solve step n+1 for these wheel states; returns the contact forces (N).
    /// Does not commit.
    pub fn solve(&mut self, wheels: &[WheelState]) -> Result<Vec<f64>, TrackError> {
        let (n, m) = (self.n, self.m);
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
        let locs: Vec<Location> = wheels
            .iter()
            .map(|w| self.location(w.x_m))
            .collect::<Result<_, _>>()?;
        let rough: Vec<f64> = wheels.iter().map(|w| self.profile.at(w.x_m)).collect();
        let need = !matches!(&self.cache, Some((s, ..)) if *s == step);
        if need {
            // The step's first request fixes its window (a later one's
            // wheels are at the same x, give or take the vehicle's answer).
            let rows = self.window(wheels);
            // Reuse the last step's matrix storage: only the window is copied.
            let mut a = match self.cache.take() {
                Some((_, a, ..)) => a,
                None => self.j_lin.clone(),
            };
            self.iteration_matrix(&mut a, &locs, wheels, &rough, &rows)?;
            let (rt, rb) = self.committed_rhs(&rows);
            self.cache = Some((step, a, rt, rb));
        }
        let (_, cached, rhs_t, rhs_b) = self.cache.as_ref().expect("just set");
        let rows = cached.band.active();
        // Modified Newton with the step's matrix; if it stalls (a contact
        // opening or closing), refactor at the current iterate: full Newton.
        let mut refreshed = false;
        let mut spare = self.refresh_storage.take();
        // Start from the last solve of this step (a coupling iteration
        // changes the wheels little), else from the constant-acceleration
        // predictor.
        let dt = self.coeffs.dt;
        // Rows outside the window keep their committed displacement.
        let mut u: Vec<f64> = match &self.pending {
            Some(p) if p.step == step => p.u.clone(),
            _ => {
                let st = &self.committed;
                let mut u = st.u.clone();
                for i in self.solved(&rows) {
                    u[i] = st.u[i] + dt * st.v[i] + 0.5 * dt * dt * st.a[i];
                }
                u
            }
        };
        let mut forces = vec![0.0; wheels.len()];
        let mut iterations = 0;
        loop {
            iterations += 1;
            let (mut rt, mut rb) = (rhs_t.clone(), rhs_b.clone());
            let (t, b) = u.split_at(n);
            for (j, (l, w)) in locs.iter().zip(wheels).enumerate() {
                let f = match w.prescribed_force_n {
                    Some(f) => f,
                    None => self.wheel_contact(j, w, l.value(t, b), rough[j]).0,
                };
                forces[j] = f;
                l.add(f, &mut rt, &mut rb);
            }
            let (mut jt, mut jb) = (vec![0.0; n], vec![0.0; m]);
            self.j_lin
                .mul_add_rows(t, b, &mut jt, &mut jb, rows.clone());
            self.add_cubic(&u, &mut jt, &mut jb, None, &rows);
            // Only the window's rows are solved (the rest of rt is ignored).
            for i in rows.clone() {
                rt[i] -= jt[i];
            }
            for j in 0..m {
                rb[j] -= jb[j];
            }
            let a = match (&spare, refreshed) {
                (Some(r), true) => r,
                _ => cached,
            };
            a.solve_in_place(&mut rt, &mut rb);
            let mut inc: f64 = 0.0;
            let mut umax: f64 = 0.0;
            for i in rows.clone() {
                u[i] += rt[i];
                inc = inc.max(rt[i].abs());
                umax = umax.max(u[i].abs());
            }
            // Modal coordinates are not lengths: measure them by their
            // largest deflection on the bridge (≈ midspan).
            for j in 0..m {
                u[n + j] += rb[j];
                let scale = self.midspan.get(j).copied().unwrap_or(1.0).abs().max(1e-12);
                inc = inc.max((rb[j] * scale).abs());
                umax = umax.max((u[n + j] * scale).abs());
            }
            if inc <= self.newton_tol * umax.max(1e-3) {
                break;
            }
            if iterations >= self.newton_max {
                return Err(TrackError::NotConverged { step, iterations });
            }
            if iterations % NEWTON_REFRESH == 0 {
                let a = spare.get_or_insert_with(|| self.j_lin.clone());
                self.tangent_at(a, &u, &locs, wheels, &rough, false, &rows)?;
                refreshed = true;
            }
        }
        self.refresh_storage = spare;
        // Forces at the converged displacement.
        let (t, b) = u.split_at(n);
        for (j, (l, w)) in locs.iter().zip(wheels).enumerate() {
            forces[j] = match w.prescribed_force_n {
                Some(f) => f,
                None => self.wheel_contact(j, w, l.value(t, b), rough[j]).0,
            };
        }
        self.newton_iterations_max = self.newton_iterations_max.max(iterations);
        self.solves += 1;
        self.newton_iterations_total += iterations as u64;
        let cf = &self.coeffs;
        let st = &self.committed;
        let mut a_new = vec![0.0; n + m];
        let mut v_new = vec![0.0; n + m];
        // Outside the window the rail is held at rest (v = a = 0).
        for i in self.solved(&rows) {
            let (v, acc) = cf.update(st.u[i], st.v[i], st.a[i], u[i]);
            v_new[i] = v;
            a_new[i] = acc;
        }
        self.pending = Some(TrackState {
            step,
            u,
            v: v_new,
            a: a_new,
            wheels: wheels.to_vec(),
            forces: forces.clone(),
        });
        Ok(forces)
    }

    /// Commit the last solve; report the bridge and the contacts.
    pub fn commit(&mut self) -> Result<TrackReport, TrackError> {
        let next = self.pending.take().ok_or(TrackError::NothingToCommit)?;
        let n = self.n;
        let mut out = 0;
        for (j, f) in next.forces.iter().enumerate() {
            let prescribed = next.wheels[j].prescribed_force_n.is_some();
            let touching = prescribed || *f > 0.0;
            if !touching {
                out += 1;
                if self.in_contact[j] {
                    self.contact_loss_events += 1;
                }
            }
            self.in_contact[j] = touching;
        }
        let mid = |v: &[f64]| {
            self.midspan
                .iter()
                .zip(&v[n..])
                .map(|(p, q)| p * q)
                .sum::<f64>()
        };
        let report = TrackReport {
            midspan_deflection_m: mid(&next.u),
            midspan_acc_ms2: mid(&next.a),
            irregularity_front_m: next
                .wheels
                .first()
                .map(|w| self.profile.at(w.x_m))
                .unwrap_or(0.0),
            wheels_out_of_contact: out,
        };
        self.committed = next;
        Ok(report)
    }
}

fn axpy_bordered(alpha: f64, x: &BorderedSpd, y: &mut BorderedSpd) {
    let n = x.n();
    for i in 0..n {
        for j in i.saturating_sub(x.band.half_bandwidth())..=i {
            let v = x.band.get(i, j);
            if v != 0.0 {
                y.band.add(i, j, alpha * v);
            }
        }
    }
    y.border += &x.border * alpha;
    y.corner += &x.corner * alpha;
}
