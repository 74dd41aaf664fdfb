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
        let c = if self.use_compliance {
            w.compliance_m_per_n.min(0.0)
        } else {
            0.0
        };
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
}
