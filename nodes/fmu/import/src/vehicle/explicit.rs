//! Explicit coupling (`--fmu-explicit`) of an FMU without state get/set.

use super::FmuVehicle;
use railcosim_coupling::{CarAcceleration, ParticipantError, WheelState};

/// A window stepped: the forces used, the wheels and cars answered, per step.
type Window = (
    Vec<Vec<f64>>,
    Vec<Vec<WheelState>>,
    Vec<Vec<CarAcceleration>>,
);

/// Explicit coupling (`--fmu-explicit`): an FMU without state get/set is
/// stepped once per window, under the forces of the window's first
/// advance; later advances of the window get the same answer, and the
/// difference to the forces they carry is the coupling's residual.
#[derive(Default)]
pub(super) struct Explicit {
    /// The window stepped: the forces used, the wheels and cars answered.
    pub(super) window: Option<Window>,
    /// The residual of the window's last advance or commit.
    pub(super) last: f64,
    pub(super) max: Option<f64>,
}

/// max |a − b| / max(|a|, `floor`) over a window of force vectors (the
/// floor, the static wheel load, keeps a wheel that lifts off from
/// dividing by nothing).
fn mismatch(a: &[Vec<f64>], b: &[Vec<f64>], floor: f64) -> f64 {
    let scale = a
        .iter()
        .flatten()
        .fold(floor.max(f64::MIN_POSITIVE), |m, x| m.max(x.abs()));
    a.iter()
        .flatten()
        .zip(b.iter().flatten())
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
        / scale
}

impl FmuVehicle {
    /// The window's answer: stepped at its first advance, the same after.
    pub(super) fn explicit_advance(
        &mut self,
        f: &[Vec<f64>],
    ) -> Result<Vec<Vec<WheelState>>, ParticipantError> {
        let stepped = self.explicit.as_ref().and_then(|e| e.window.as_ref());
        if let Some((used, wheels, _)) = stepped {
            if used.len() == f.len() {
                let floor = self.statics.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                let r = mismatch(f, used, floor);
                let wheels = wheels.clone();
                if let Some(e) = self.explicit.as_mut() {
                    e.last = r;
                }
                return Ok(wheels);
            }
            return Err(ParticipantError::out_of_order(
                &self.name,
                "an advance of another window before the commit of the stepped one",
            ));
        }
        let (mut wheels, mut cars) = (Vec::with_capacity(f.len()), Vec::with_capacity(f.len()));
        for (k, fk) in f.iter().enumerate() {
            let (w, c) = self
                .step(self.step + k as u64, fk)
                .map_err(|e| self.fail(e))?;
            wheels.push(w);
            cars.push(c);
        }
        if let Some(e) = self.explicit.as_mut() {
            e.window = Some((f.to_vec(), wheels.clone(), cars));
            e.last = 0.0;
        }
        Ok(wheels)
    }

    pub(super) fn explicit_commit(
        &mut self,
        f: Option<&[Vec<f64>]>,
    ) -> Result<(), ParticipantError> {
        if let Some(f) = f {
            self.explicit_advance(f)?;
        }
        let Some(e) = self.explicit.as_mut() else {
            return Ok(());
        };
        let Some((used, mut wheels, cars)) = e.window.take() else {
            return Err(ParticipantError::out_of_order(
                &self.name,
                "commit without a preceding advance",
            ));
        };
        e.max = Some(e.max.unwrap_or(0.0).max(e.last));
        self.step += used.len() as u64;
        if let Some(last) = wheels.pop() {
            self.committed_wheels = last;
        }
        self.committed_cars = Some(cars);
        Ok(())
    }
}
