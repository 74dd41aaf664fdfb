//! Hertz wheel-rail contact, each wheel with its own step compliance.

use super::{TrackBridge, HERTZ_ITERATIONS};
use crate::TrackError;
use railcosim_coupling::WheelState;

impl TrackBridge {
    pub(super) fn contact_force(&self, delta: f64) -> (f64, f64) {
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
    pub(super) fn wheel_contact(
        &self,
        j: usize,
        w: &WheelState,
        surface: f64,
        rough: f64,
    ) -> Result<(f64, f64), TrackError> {
        let c = self.compliance(w);
        let a = self.y0[j] + w.w_m - c * w.assumed_force_n - surface - rough;
        if c == 0.0 || a <= 0.0 {
            return Ok(self.contact_force(a));
        }
        // g(F) = F − h(a + cF) is increasing and concave: Newton from the right
        // (F = h(a), where g ≥ 0) converges monotonically, quadratically near
        // the root; not converging in HERTZ_ITERATIONS means a state that is
        // not physical (a compliance or a compression far out of range).
        let mut f = self.contact_force(a).0;
        let mut converged = false;
        for _ in 0..HERTZ_ITERATIONS {
            let (h, dh) = self.contact_force(a + c * f);
            let g = f - h;
            let step = g / (1.0 - c * dh);
            f -= step;
            if step.abs() <= 1e-13 * f.abs().max(1.0) {
                converged = true;
                break;
            }
        }
        if !converged {
            return Err(TrackError::ContactNotConverged {
                step: self.committed.step + 1,
                wheel: j,
                iterations: HERTZ_ITERATIONS,
            });
        }
        let f = f.max(0.0);
        let (_, dh) = self.contact_force(a + c * f);
        Ok((f, dh / (1.0 - c * dh)))
    }

    /// The wheel's step compliance as the contact takes it (m/N, ≤ 0; 0
    /// when coupling.wheel_compliance is off).
    pub(super) fn compliance(&self, w: &WheelState) -> f64 {
        if self.use_compliance {
            w.compliance_m_per_n.min(0.0)
        } else {
            0.0
        }
    }

    /// Wheel j's contact force (N) and stiffness (N/m) with its compliance
    /// c left to the caller: at s̃ = surface − c·F, F = h(y₀ + w − c·F_assumed
    /// − s̃ − r) is `wheel_contact`'s force with no iteration of its own
    /// (contact_cubic.rs puts −c on G's diagonal). A prescribed force: (f, 0).
    pub(super) fn contact_beside_compliance(
        &self,
        j: usize,
        w: &WheelState,
        s_tilde: f64,
        rough: f64,
    ) -> (f64, f64) {
        if let Some(f) = w.prescribed_force_n {
            return (f, 0.0);
        }
        let c = self.compliance(w);
        self.contact_force(self.y0[j] + w.w_m - c * w.assumed_force_n - s_tilde - rough)
    }
}
