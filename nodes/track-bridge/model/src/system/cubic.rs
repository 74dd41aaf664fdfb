//! The nonlinear track's cubic pads and ballast (docs/model.md "Track"):
//! extra force K₃Δ³ over each spring's linear part, evaluated sleeper by
//! sleeper from flat arrays (a spring is two unknowns and a constant: no
//! per-spring vectors to chase on a step's hot path).

use railcosim_dynamics::BorderedSpd;
use std::ops::Range;

/// One sleeper's two cubic springs: the pad Δ = w_rail − w_sleeper and the
/// ballast Δ = w_sleeper − (the bridge's deflection under it, on the bridge).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Sleeper {
    /// The rail's deflection DOF above the sleeper.
    rail: usize,
    /// The sleeper's DOF.
    sleeper: usize,
    /// K₃ of the pad and of the ballast (N/m³, all rails together).
    pad_k3: f64,
    ballast_k3: f64,
    /// Offset of this sleeper's modal weights −φ_c(x) in `bridge_weights`,
    /// for a sleeper on the bridge.
    modes: Option<usize>,
}

/// The cubic springs of the track, in track order.
#[derive(Debug, Clone, PartialEq, Default)]
pub(super) struct CubicSprings {
    sleepers: Vec<Sleeper>,
    /// m weights per sleeper on the bridge.
    bridge_weights: Vec<f64>,
    /// Indices of the sleepers on the bridge, ascending (their ballast acts
    /// on the modes, which are always solved).
    on_bridge: Vec<usize>,
    /// Whether rail and sleeper rows grow along `sleepers` (then a window's
    /// sleepers are found by bisection, else all are visited).
    ordered: bool,
}

/// What a spring contributes at its deformation: extra force f = K₃Δ³ and
/// tangent k = 3K₃Δ² on Δ = lᵀu.
#[inline]
fn cubic(k3: f64, d: f64) -> (f64, f64) {
    (k3 * d * d * d, 3.0 * k3 * d * d)
}

impl CubicSprings {
    pub fn is_empty(&self) -> bool {
        self.sleepers.is_empty()
    }

    /// Add a sleeper (in track order) with its pad's and ballast's K₃, and
    /// the ballast's modal weights −φ_c(x) when it stands on the bridge.
    pub fn push(
        &mut self,
        rail: usize,
        sleeper: usize,
        pad_k3: f64,
        ballast_k3: f64,
        bridge_weights: &[f64],
    ) {
        let modes = (!bridge_weights.is_empty()).then(|| {
            self.on_bridge.push(self.sleepers.len());
            let at = self.bridge_weights.len();
            self.bridge_weights.extend_from_slice(bridge_weights);
            at
        });
        let ordered = match self.sleepers.last() {
            None => true,
            Some(p) => self.ordered && p.rail.max(p.sleeper) < rail.min(sleeper),
        };
        self.sleepers.push(Sleeper {
            rail,
            sleeper,
            pad_k3,
            ballast_k3,
            modes,
        });
        self.ordered = ordered;
    }

    /// The sleepers with a spring on the rows `rows`: a range of `sleepers`.
    fn window(&self, rows: &Range<usize>) -> Range<usize> {
        if !self.ordered {
            return 0..self.sleepers.len();
        }
        let a = self
            .sleepers
            .partition_point(|s| s.rail.max(s.sleeper) < rows.start);
        let b = self
            .sleepers
            .partition_point(|s| s.rail.min(s.sleeper) < rows.end);
        a..b.max(a)
    }

    /// Cubic forces (added to `ft`, `fb`; skipped without) and tangents
    /// (into `tan`) of the springs acting on the solved rows `rows`: a
    /// spring whose row (the pad's rail DOF, the ballast's sleeper DOF) is
    /// active, and the ballast on the bridge. Sleeper by sleeper, pad before
    /// ballast, with the operations of a general l·f and k·l·lᵀ (the same
    /// bits as the per-spring form this replaced).
    pub fn add(
        &self,
        n: usize,
        u: &[f64],
        mut forces: Option<(&mut [f64], &mut [f64])>,
        mut tan: Option<&mut BorderedSpd>,
        rows: &Range<usize>,
    ) {
        let (t, b) = u.split_at(n);
        let visit = |_: usize, s: &Sleeper| {
            if rows.contains(&s.rail) {
                let (f, kt) = cubic(s.pad_k3, t[s.rail] - t[s.sleeper]);
                if let Some((ft, _)) = forces.as_mut() {
                    ft[s.rail] += f;
                    ft[s.sleeper] -= f;
                }
                if let Some(a) = tan.as_deref_mut() {
                    // k·l·lᵀ of l = e_rail − e_sleeper, lower triangle.
                    a.band.add(s.rail, s.rail, kt);
                    a.band
                        .add(s.rail.max(s.sleeper), s.rail.min(s.sleeper), -kt);
                    a.band.add(s.sleeper, s.sleeper, kt);
                }
            }
            let Some((weights, modal)) = self.ballast_on(s, b, rows) else {
                return;
            };
            let (f, kt) = cubic(s.ballast_k3, t[s.sleeper] + modal);
            if let Some((ft, fb)) = forces.as_mut() {
                ft[s.sleeper] += f;
                for (x, w) in fb.iter_mut().zip(weights) {
                    *x += w * f;
                }
            }
            if let Some(a) = tan.as_deref_mut() {
                a.band.add(s.sleeper, s.sleeper, kt);
                for (c, wc) in weights.iter().enumerate() {
                    a.border[(s.sleeper, c)] += kt * wc;
                }
                for (c, wc) in weights.iter().enumerate() {
                    for (d, wd) in weights.iter().enumerate() {
                        a.corner[(c, d)] += kt * wc * wd;
                    }
                }
            }
        };
        self.each_on(rows, visit);
    }

    /// A sleeper's ballast when it acts on `rows` (its sleeper solved, or
    /// on the bridge, whose modes always are): its modal weights −φ_c(x)
    /// (empty off the bridge) and the bridge's part of its deformation,
    /// Σ w·q over the modes `b`.
    #[inline(always)]
    fn ballast_on<'a>(
        &'a self,
        s: &Sleeper,
        b: &[f64],
        rows: &Range<usize>,
    ) -> Option<(&'a [f64], f64)> {
        let weights = s.modes.map(|at| &self.bridge_weights[at..at + b.len()]);
        if !(rows.contains(&s.sleeper) || weights.is_some()) {
            return None;
        }
        let w = weights.unwrap_or_default();
        Some((w, w.iter().zip(b).map(|(w, q)| w * q).sum()))
    }

    /// `visit` every sleeper with a spring on the rows `rows`, in track
    /// order: the bridge's sleepers before the window, the window's, the
    /// bridge's after it (three plain loops: a chained iterator's
    /// bookkeeping cost as much as the springs).
    #[inline(always)]
    fn each_on(&self, rows: &Range<usize>, mut visit: impl FnMut(usize, &Sleeper)) {
        let win = self.window(rows);
        let (before, after) = {
            let at = |k: usize| self.on_bridge.partition_point(|&j| j < k);
            (
                &self.on_bridge[..at(win.start)],
                &self.on_bridge[at(win.end)..],
            )
        };
        for &k in before {
            visit(k, &self.sleepers[k]);
        }
        for (k, s) in self.sleepers[win.clone()].iter().enumerate() {
            visit(win.start + k, s);
        }
        for &k in after {
            visit(k, &self.sleepers[k]);
        }
    }

    /// The springs' share of the residual after a Newton step δ (`dt` on
    /// the banded rows, read as zero off `rows`; `db` on the modes) to `u`,
    /// taken with the tangents at `at`:
    /// r += l·(k·lᵀδ − (f(lᵀu) − f(lᵀu − lᵀδ))), k = 3K₃(lᵀat)². With the
    /// step solved exactly, A δ = r, this and the contacts' like share are
    /// the whole new residual: the linear part's product cancels (stepper.rs
    /// `global_iteration`).
    #[allow(clippy::too_many_arguments)]
    pub fn add_step_residual(
        &self,
        n: usize,
        u: &[f64],
        dt: &[f64],
        db: &[f64],
        at: &[f64],
        rt: &mut [f64],
        rb: &mut [f64],
        rows: &Range<usize>,
    ) {
        let (t, b) = u.split_at(n);
        let (at_t, at_b) = at.split_at(n);
        let d = |i: usize| if rows.contains(&i) { dt[i] } else { 0.0 };
        // k·dδ − (f(Δ) − f(Δ − dδ)) of one spring.
        let share = |k3: f64, delta_u: f64, step: f64, tangent_at: f64| {
            let old = delta_u - step;
            let kt = 3.0 * k3 * tangent_at * tangent_at;
            kt * step - (k3 * delta_u * delta_u * delta_u - k3 * old * old * old)
        };
        self.each_on(rows, |_, s: &Sleeper| {
            if rows.contains(&s.rail) {
                let e = share(
                    s.pad_k3,
                    t[s.rail] - t[s.sleeper],
                    d(s.rail) - d(s.sleeper),
                    at_t[s.rail] - at_t[s.sleeper],
                );
                rt[s.rail] += e;
                rt[s.sleeper] -= e;
            }
            let Some((w, modal_u)) = self.ballast_on(s, b, rows) else {
                return;
            };
            let modal = |x: &[f64]| -> f64 { w.iter().zip(x).map(|(w, q)| w * q).sum() };
            let e = share(
                s.ballast_k3,
                t[s.sleeper] + modal_u,
                d(s.sleeper) + modal(db),
                at_t[s.sleeper] + modal(at_b),
            );
            rt[s.sleeper] += e;
            for (x, wc) in rb.iter_mut().zip(w) {
                *x += wc * e;
            }
        });
    }

    /// The tangents k = 3K₃(lᵀat)² of the springs acting on `rows` (as
    /// `add` takes them, the same bits), pad and ballast by sleeper, into
    /// `out` (2 a sleeper; the others' entries left as they were).
    pub fn tangents(&self, n: usize, at: &[f64], rows: &Range<usize>, out: &mut Vec<f64>) {
        let (t, b) = at.split_at(n);
        out.resize(2 * self.sleepers.len(), 0.0);
        self.each_on(rows, |k, s: &Sleeper| {
            if rows.contains(&s.rail) {
                out[2 * k] = cubic(s.pad_k3, t[s.rail] - t[s.sleeper]).1;
            }
            if let Some((_, modal)) = self.ballast_on(s, b, rows) {
                out[2 * k + 1] = cubic(s.ballast_k3, t[s.sleeper] + modal).1;
            }
        });
    }

    /// What a matrix with the springs' tangents `k` (from `tangents`,
    /// added on `rows` as `add` does) leaves of their force at `u`,
    /// subtracted from (`rt`, `rb`): r −= l·(f(lᵀu) − k·lᵀu_w), u_w being
    /// u with the rows off `rows` (held, outside the matrix) read as zero.
    /// With A = J + K the window's rows of J u + f(u) = b read
    /// A u_w = b − J_held u_held − this remainder (contact_cubic.rs).
    pub fn sub_remainder(
        &self,
        n: usize,
        u: &[f64],
        k: &[f64],
        rt: &mut [f64],
        rb: &mut [f64],
        rows: &Range<usize>,
    ) {
        let (t, b) = u.split_at(n);
        let solved = |i: usize| if rows.contains(&i) { t[i] } else { 0.0 };
        self.each_on(rows, |i, s: &Sleeper| {
            if rows.contains(&s.rail) {
                let delta = t[s.rail] - t[s.sleeper];
                let delta_w = solved(s.rail) - solved(s.sleeper);
                let e = s.pad_k3 * delta * delta * delta - k[2 * i] * delta_w;
                rt[s.rail] -= e;
                rt[s.sleeper] += e;
            }
            let Some((w, modal)) = self.ballast_on(s, b, rows) else {
                return;
            };
            let delta = t[s.sleeper] + modal;
            let delta_w = solved(s.sleeper) + modal;
            let e = s.ballast_k3 * delta * delta * delta - k[2 * i + 1] * delta_w;
            rt[s.sleeper] -= e;
            for (x, wc) in rb.iter_mut().zip(w) {
                *x -= wc * e;
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::CubicSprings;
    use railcosim_dynamics::BorderedSpd;
    use std::ops::Range;

    /// Five sleepers (rail DOF 3k, sleeper DOF 3k+2), the last two on a
    /// two-mode bridge; the window's rows 3..14 leave sleeper 0 held and
    /// the bridge's ballast active beyond the window. With a state u and a
    /// tangent point: (springs, n, m, rows, u, at).
    fn fixture() -> (CubicSprings, usize, usize, Range<usize>, Vec<f64>, Vec<f64>) {
        let (n, m) = (15, 2);
        let mut c = CubicSprings::default();
        for k in 0..5 {
            let w: &[f64] = if k >= 3 { &[-0.8, 0.3] } else { &[] };
            c.push(3 * k, 3 * k + 2, 2e13 * (1.0 + k as f64), 5e12, w);
        }
        let f = |i: usize, a: f64| 1e-4 * (a * i as f64 + 0.3).sin();
        let u: Vec<f64> = (0..n + m).map(|i| f(i, 1.3)).collect();
        let at: Vec<f64> = (0..n + m).map(|i| f(i, 0.7)).collect();
        (c, n, m, 3..14, u, at)
    }

    /// `x` zero off the window's rows (held), kept on the modes.
    fn on_solved(x: &[f64], n: usize, rows: &Range<usize>) -> Vec<f64> {
        (0..x.len())
            .map(|i| {
                if i >= n || rows.contains(&i) {
                    x[i]
                } else {
                    0.0
                }
            })
            .collect()
    }

    #[test]
    fn the_remainder_is_the_force_less_the_tangent_on_the_solved_rows() {
        let (c, n, m, rows, u, at) = fixture();
        let solved = on_solved(&u, n, &rows);
        // f(u) − K(at)·u_w from the springs' forces and tangent matrix.
        let mut tan = BorderedSpd::zeros(n, 4, m);
        c.add(n, &at, None, Some(&mut tan), &rows);
        let (mut ku_t, mut ku_b) = (vec![0.0; n], vec![0.0; m]);
        tan.mul_add(&solved[..n], &solved[n..], &mut ku_t, &mut ku_b);
        let (mut f_t, mut f_b) = (vec![0.0; n], vec![0.0; m]);
        c.add(n, &u, Some((&mut f_t, &mut f_b)), None, &rows);
        let (mut got_t, mut got_b) = (vec![0.0; n], vec![0.0; m]);
        let mut k = Vec::new();
        c.tangents(n, &at, &rows, &mut k);
        c.sub_remainder(n, &u, &k, &mut got_t, &mut got_b, &rows);
        let scale = f_t.iter().chain(&f_b).fold(0.0f64, |a, b| a.max(b.abs()));
        assert!(scale > 1.0);
        let want = rows
            .clone()
            .map(|i| (got_t[i], ku_t[i] - f_t[i]))
            .chain((0..m).map(|j| (got_b[j], ku_b[j] - f_b[j])));
        for (k, (got, want)) in want.enumerate() {
            assert!(
                (got - want).abs() <= 1e-12 * scale,
                "entry {k}: {got} vs {want}"
            );
        }
    }

    #[test]
    fn a_steps_residual_share_is_the_tangent_times_the_step_less_the_force_change() {
        let (c, n, m, rows, u, at) = fixture();
        // The step: zero off the window's rows (held) but on the modes.
        let step: Vec<f64> = (0..n + m)
            .map(|i| 0.2e-4 * (2.1 * i as f64 + 0.3).sin())
            .collect();
        let delta = on_solved(&step, n, &rows);
        let before: Vec<f64> = u.iter().zip(&delta).map(|(a, d)| a - d).collect();
        // The reference from the springs' forces and their tangent matrix.
        let mut tan = BorderedSpd::zeros(n, 4, m);
        c.add(n, &at, None, Some(&mut tan), &rows);
        let (mut want_t, mut want_b) = (vec![0.0; n], vec![0.0; m]);
        tan.mul_add(&delta[..n], &delta[n..], &mut want_t, &mut want_b);
        let (mut cu_t, mut cu_b) = (vec![0.0; n], vec![0.0; m]);
        c.add(n, &u, Some((&mut cu_t, &mut cu_b)), None, &rows);
        let (mut c0_t, mut c0_b) = (vec![0.0; n], vec![0.0; m]);
        c.add(n, &before, Some((&mut c0_t, &mut c0_b)), None, &rows);
        let (mut got_t, mut got_b) = (vec![0.0; n], vec![0.0; m]);
        c.add_step_residual(
            n,
            &u,
            &delta[..n],
            &delta[n..],
            &at,
            &mut got_t,
            &mut got_b,
            &rows,
        );
        let scale = cu_t.iter().chain(&cu_b).fold(0.0f64, |a, b| a.max(b.abs()));
        assert!(scale > 1.0);
        for i in rows.clone() {
            let want = want_t[i] - (cu_t[i] - c0_t[i]);
            assert!(
                (got_t[i] - want).abs() <= 1e-12 * scale,
                "row {i}: {} vs {want}",
                got_t[i]
            );
        }
        for j in 0..m {
            let want = want_b[j] - (cu_b[j] - c0_b[j]);
            assert!(
                (got_b[j] - want).abs() <= 1e-12 * scale,
                "mode {j}: {} vs {want}",
                got_b[j]
            );
        }
    }
}
