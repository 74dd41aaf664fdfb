//! Two simple vehicles for validation and for swapping models.

use crate::{check_forces, Kinematic, VehicleError, VehicleModel};
use nalgebra::{DMatrix, DVector};
use railcosim_coupling::{CarAcceleration, WheelState};
use railcosim_dynamics::{Kinematics, LinearNewmark, Newmark};
use railcosim_scenario::{CarRange, Scenario};

/// Constant vertical forces (the static axle loads) moving at the train speed.
pub struct MovingForces {
    pub kinematic: Kinematic,
    pub cars: usize,
    pub force_n: f64,
}

impl MovingForces {
    pub fn new(s: &Scenario) -> Self {
        Self::for_cars(s, CarRange::all(s))
    }

    pub fn for_cars(s: &Scenario, cars: CarRange) -> Self {
        MovingForces {
            kinematic: Kinematic::for_cars(s, cars),
            cars: cars.count(),
            force_n: s.static_axle_load_n(),
        }
    }
}

impl VehicleModel for MovingForces {
    /// The step index: a moving force has no other state.
    type State = u64;
    fn wheel_count(&self) -> usize {
        4 * self.cars
    }
    fn car_count(&self) -> usize {
        self.cars
    }
    fn static_contact_forces(&self) -> Vec<f64> {
        vec![self.force_n; self.wheel_count()]
    }
    fn initial_state(&self) -> u64 {
        0
    }
    fn advance(&self, committed: &u64, forces: &[f64]) -> Result<u64, VehicleError> {
        check_forces(self.wheel_count(), forces)?;
        Ok(committed + 1)
    }
    fn wheels(&self, step: &u64) -> Vec<WheelState> {
        (0..self.wheel_count())
            .map(|j| WheelState {
                x_m: self.kinematic.x(j, *step),
                w_m: 0.0,
                v_ms: 0.0,
                prescribed_force_n: Some(self.force_n),
                assumed_force_n: self.force_n,
                compliance_m_per_n: 0.0,
            })
            .collect()
    }
    fn car_accelerations(&self, _: &u64) -> Vec<CarAcceleration> {
        vec![CarAcceleration::default(); self.cars]
    }
    /// Prescribed forces: nothing responds.
    fn response_blocks(&self) -> Vec<(usize, usize)> {
        Vec::new()
    }
}

/// Per axle: a sprung mass m_s = M_c/4 + M_b/2 on a spring-damper over the
/// wheelset mass M_w. The spring is the primary and half the secondary
/// stiffness in series (what one axle carries of the series suspension), the
/// damper half the secondary damper: bounce ≈ 0.68 Hz against the SKS300
/// car's 0.72 Hz (docs/model.md).
pub struct SprungMasses {
    pub kinematic: Kinematic,
    pub cars: usize,
    pub sprung_mass_kg: f64,
    pub unsprung_mass_kg: f64,
    pub stiffness_n_per_m: f64,
    pub damping_ns_per_m: f64,
    static_force_n: f64,
    axle: LinearNewmark,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SprungState {
    pub step: u64,
    /// The contact forces this state was advanced with (N).
    pub contact_forces_n: Vec<f64>,
    /// Per axle: DOF 0 sprung mass, DOF 1 wheelset.
    pub axles: Vec<Kinematics>,
}

impl SprungMasses {
    pub fn new(s: &Scenario) -> Result<Self, VehicleError> {
        Self::for_cars(s, CarRange::all(s))
    }

    pub fn for_cars(s: &Scenario, cars: CarRange) -> Result<Self, VehicleError> {
        let c = &s.train.car;
        let ms = c.body_mass_kg / 4.0 + c.bogie_mass_kg / 2.0;
        let mw = c.wheelset_mass_kg;
        let ks = 0.5 * c.secondary_stiffness_n_per_m;
        let k = ks * c.primary_stiffness_n_per_m / (ks + c.primary_stiffness_n_per_m);
        let cd = 0.5 * c.secondary_damping_ns_per_m;
        let m = DMatrix::from_row_slice(2, 2, &[ms, 0.0, 0.0, mw]);
        let kk = DMatrix::from_row_slice(2, 2, &[k, -k, -k, k]);
        let cc = DMatrix::from_row_slice(2, 2, &[cd, -cd, -cd, cd]);
        let scheme = Newmark {
            beta: s.integration.newmark_beta,
            gamma: s.integration.newmark_gamma,
        };
        let axle = LinearNewmark::new(m, cc, kk, scheme, s.run.dt_s)
            .map_err(|source| VehicleError::Integration { car: 0, source })?;
        Ok(SprungMasses {
            kinematic: Kinematic::for_cars(s, cars),
            cars: cars.count(),
            sprung_mass_kg: ms,
            unsprung_mass_kg: mw,
            stiffness_n_per_m: k,
            damping_ns_per_m: cd,
            static_force_n: s.static_axle_load_n(),
            axle,
        })
    }

    pub fn matrices(&self) -> (&DMatrix<f64>, &DMatrix<f64>, &DMatrix<f64>) {
        (&self.axle.m, &self.axle.c, &self.axle.k)
    }
}

impl VehicleModel for SprungMasses {
    type State = SprungState;
    fn wheel_count(&self) -> usize {
        4 * self.cars
    }
    fn car_count(&self) -> usize {
        self.cars
    }
    fn static_contact_forces(&self) -> Vec<f64> {
        vec![self.static_force_n; self.wheel_count()]
    }
    fn initial_state(&self) -> SprungState {
        SprungState {
            step: 0,
            contact_forces_n: self.static_contact_forces(),
            axles: vec![Kinematics::zeros(2); self.wheel_count()],
        }
    }
    fn advance(
        &self,
        committed: &SprungState,
        forces: &[f64],
    ) -> Result<SprungState, VehicleError> {
        check_forces(self.wheel_count(), forces)?;
        let axles = committed
            .axles
            .iter()
            .zip(forces)
            .map(|(k, f)| {
                self.axle
                    .step(k, &DVector::from_vec(vec![0.0, -(f - self.static_force_n)]))
            })
            .collect();
        Ok(SprungState {
            step: committed.step + 1,
            contact_forces_n: forces.to_vec(),
            axles,
        })
    }
    fn wheels(&self, s: &SprungState) -> Vec<WheelState> {
        s.axles
            .iter()
            .enumerate()
            .map(|(j, k)| WheelState {
                x_m: self.kinematic.x(j, s.step),
                w_m: k.u[1],
                v_ms: k.v[1],
                prescribed_force_n: None,
                assumed_force_n: s.contact_forces_n[j],
                compliance_m_per_n: 0.0,
            })
            .collect()
    }
    fn car_accelerations(&self, s: &SprungState) -> Vec<CarAcceleration> {
        s.axles
            .chunks(4)
            .map(|a| CarAcceleration {
                centre_ms2: a.iter().map(|k| k.a[0]).sum::<f64>() / 4.0,
                front_ms2: (a[0].a[0] + a[1].a[0]) / 2.0,
                rear_ms2: (a[2].a[0] + a[3].a[0]) / 2.0,
            })
            .collect()
    }
    /// Each axle on its own.
    fn response_blocks(&self) -> Vec<(usize, usize)> {
        (0..self.wheel_count()).map(|j| (j, 1)).collect()
    }
}
