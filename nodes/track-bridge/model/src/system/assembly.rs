//! Mesh, numbering and assembly of the track-bridge matrices, and the
//! static equilibrium under the initial loads.

use super::{irregularity_profile, Location, TrackBridge, TrackState};
use crate::bridge::BridgeModes;
use crate::rail::{BeamSection, Element};
use crate::TrackError;
use railcosim_coupling::WheelState;
use railcosim_dynamics::{BandRows, BorderedSpd, Newmark, SparseRows};
use railcosim_scenario::{Scenario, TrackModel};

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
        let mut cubic = super::cubic::CubicSprings::default();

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
                    cubic.push(
                        dof_w[k],
                        ds,
                        rs * sup.pad_cubic_stiffness_n_per_m3,
                        rs * sup.ballast_cubic_stiffness_n_per_m3,
                        &ballast.bottom,
                    );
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
            damp_rows: SparseRows::of(&damp.band),
            mass_rows: BandRows::of(&mass.band),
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
            contact_newton: s.integration.contact_newton,
            segment_steps: railcosim_coupling::checkpoint_span(
                s.run.checkpoint_every as u64,
                s.coupling.window_steps,
            ),
            rail: None,
            contact_step: None,
            cubic_step: None,
            places: None,
            columns: Default::default(),
            newton_scratch: Default::default(),
            buffers: Default::default(),
            midspan,
            moving: 0..n,
            committed: TrackState {
                step: 0,
                u: vec![0.0; n + m],
                v: vec![0.0; n + m],
                a: vec![0.0; n + m],
                wheels: wheels.to_vec(),
                forces: static_forces.to_vec(),
            },
            pending: None,
            marked: None,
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

    /// Static solve under the initial loads; fixes each wheel's reference
    /// height so that its contact carries the static force at step 0.
    pub(super) fn static_equilibrium(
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
            self.cubic.add(
                n,
                &u,
                Some((&mut neg.0, &mut neg.1)),
                Some(&mut tan),
                &(0..n),
            );
            for i in 0..n {
                rt[i] -= neg.0[i];
            }
            for j in 0..m {
                rb[j] -= neg.1[j];
            }
            let tan = tan.factor().map_err(TrackError::Solver)?;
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
