//! The 10-DOF SKS300 carriage (seed eqs. 1-10) and a train of identical,
//! uncoupled cars.
//!
//! DOFs of one car: 0 body bounce w_c, 1 body pitch φ_c, 2/3 front bogie
//! bounce/pitch, 4/5 rear bogie bounce/pitch, 6..9 wheelsets (front bogie
//! front, front bogie rear, rear bogie front, rear bogie rear). The vertical
//! displacement of a point at s (m, forward positive) on a body is w + s·φ.

use crate::rubber::{calibrate, BergMemory, BergParams};
use crate::{check_forces, Kinematic, VehicleError, VehicleModel};
use nalgebra::{DMatrix, DVector};
use railcosim_coupling::{CarAcceleration, WheelState};
use railcosim_dynamics::{
    step_nonlinear, Internal, Kinematics, LinearNewmark, Newmark, NewtonSettings, NonlinearSystem,
};
use railcosim_scenario::{CarRange, Scenario, Suspension};

pub const DOF: usize = 10;

/// One suspension element between two points of the car.
#[derive(Debug, Clone, PartialEq)]
pub struct Element {
    /// Element compression d = bᵀu (m); its force acts as b·F on the DOFs.
    pub b: DVector<f64>,
    pub kind: ElementKind,
    pub label: &'static str,
}

#[derive(Debug, Clone, PartialEq)]
pub enum ElementKind {
    Linear { k: f64, c: f64 },
    Berg(BergParams),
}

/// One carriage's matrices and elements.
#[derive(Debug, Clone)]
pub struct Car {
    pub mass: DMatrix<f64>,
    /// Stiffness and damping of the linear elements only.
    pub k_lin: DMatrix<f64>,
    pub c_lin: DMatrix<f64>,
    pub berg: Vec<(DVector<f64>, BergParams)>,
    pub elements: Vec<Element>,
    /// L_c (m), for the accelerations over the bogies.
    pub half_bogie_distance_m: f64,
}

impl Car {
    /// Build the car of the scenario with its suspension type.
    pub fn new(s: &Scenario) -> Result<Car, VehicleError> {
        let c = &s.train.car;
        let (lc, lt) = (c.half_bogie_distance_m, c.half_wheelbase_m);
        let mut m = DMatrix::zeros(DOF, DOF);
        let diag = [
            c.body_mass_kg,
            c.body_pitch_inertia_kgm2,
            c.bogie_mass_kg,
            c.bogie_pitch_inertia_kgm2,
            c.bogie_mass_kg,
            c.bogie_pitch_inertia_kgm2,
            c.wheelset_mass_kg,
            c.wheelset_mass_kg,
            c.wheelset_mass_kg,
            c.wheelset_mass_kg,
        ];
        for (i, d) in diag.iter().enumerate() {
            m[(i, i)] = *d;
        }
        let grid = &s.train.rubber_calibration;
        let secondary = if s.train.suspension == Suspension::RubberSecondary {
            let cal = calibrate(
                &s.train.rubber_secondary,
                grid,
                c.secondary_stiffness_n_per_m,
                c.secondary_damping_ns_per_m,
            )
            .map_err(|source| VehicleError::Calibration {
                which: "secondary",
                source,
            })?;
            ElementKind::Berg(cal.params)
        } else {
            ElementKind::Linear {
                k: c.secondary_stiffness_n_per_m,
                c: c.secondary_damping_ns_per_m,
            }
        };
        let primary = if s.train.suspension == Suspension::RubberPrimary {
            let cal = calibrate(
                &s.train.rubber_primary,
                grid,
                c.primary_stiffness_n_per_m,
                c.primary_damping_ns_per_m,
            )
            .map_err(|source| VehicleError::Calibration {
                which: "primary",
                source,
            })?;
            ElementKind::Berg(cal.params)
        } else {
            ElementKind::Linear {
                k: c.primary_stiffness_n_per_m,
                c: c.primary_damping_ns_per_m,
            }
        };
        let vec = |entries: &[(usize, f64)]| {
            let mut b = DVector::zeros(DOF);
            for &(i, v) in entries {
                b[i] = v;
            }
            b
        };
        let mut elements = vec![
            Element {
                b: vec(&[(0, 1.0), (1, lc), (2, -1.0)]),
                kind: secondary.clone(),
                label: "secondary front",
            },
            Element {
                b: vec(&[(0, 1.0), (1, -lc), (4, -1.0)]),
                kind: secondary,
                label: "secondary rear",
            },
        ];
        let wheel_on = [(2, 3, lt), (2, 3, -lt), (4, 5, lt), (4, 5, -lt)];
        for (j, &(bw, bp, t)) in wheel_on.iter().enumerate() {
            elements.push(Element {
                b: vec(&[(bw, 1.0), (bp, t), (6 + j, -1.0)]),
                kind: primary.clone(),
                label: "primary",
            });
        }
        let mut k_lin = DMatrix::zeros(DOF, DOF);
        let mut c_lin = DMatrix::zeros(DOF, DOF);
        let mut berg = Vec::new();
        for e in &elements {
            match &e.kind {
                ElementKind::Linear { k, c } => {
                    let bbt = &e.b * e.b.transpose();
                    k_lin += &bbt * *k;
                    c_lin += &bbt * *c;
                }
                ElementKind::Berg(p) => berg.push((e.b.clone(), *p)),
            }
        }
        Ok(Car {
            mass: m,
            k_lin,
            c_lin,
            berg,
            elements,
            half_bogie_distance_m: lc,
        })
    }

    /// Stiffness and damping with every element at its type-1 (equivalent
    /// linear) value: what the modal analysis uses.
    pub fn equivalent_linear(s: &Scenario) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
        let mut lin = s.clone();
        lin.train.suspension = Suspension::Linear;
        let car = Car::new(&lin).expect("type 1 needs no calibration");
        (car.mass, car.k_lin, car.c_lin)
    }
}

impl NonlinearSystem for Car {
    type Memory = Vec<BergMemory>;
    fn mass(&self) -> &DMatrix<f64> {
        &self.mass
    }
    fn internal(
        &self,
        u: &DVector<f64>,
        v: &DVector<f64>,
        committed: &Self::Memory,
        dt: f64,
    ) -> Internal<Self::Memory> {
        let mut force = &self.k_lin * u + &self.c_lin * v;
        let mut stiffness = self.k_lin.clone();
        let mut memory = Vec::with_capacity(self.berg.len());
        for ((b, p), mem) in self.berg.iter().zip(committed) {
            let ev = p.eval(b.dot(u), mem, dt);
            force.axpy(ev.force, b, 1.0);
            stiffness.ger(ev.tangent, b, b, 1.0);
            memory.push(ev.memory);
        }
        Internal {
            force,
            stiffness,
            damping: self.c_lin.clone(),
            memory,
        }
    }
}

/// State of one car.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CarState {
    pub kin: Kinematics,
    pub berg: Vec<BergMemory>,
}

/// State of the train at one step.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrainState {
    pub step: u64,
    pub cars: Vec<CarState>,
    /// The contact forces this state was advanced with (N).
    pub contact_forces_n: Vec<f64>,
}

/// N identical, uncoupled SKS300 cars.
pub struct Sks300Train {
    pub car: Car,
    pub cars: usize,
    pub kinematic: Kinematic,
    linear: Option<LinearNewmark>,
    scheme: Newmark,
    newton: NewtonSettings,
    static_force_n: f64,
}

impl Sks300Train {
    pub fn new(s: &Scenario) -> Result<Self, VehicleError> {
        Self::for_cars(s, CarRange::all(s))
    }

    pub fn for_cars(s: &Scenario, cars: CarRange) -> Result<Self, VehicleError> {
        let car = Car::new(s)?;
        let scheme = Newmark {
            beta: s.integration.newmark_beta,
            gamma: s.integration.newmark_gamma,
        };
        let linear = if car.berg.is_empty() {
            Some(
                LinearNewmark::new(
                    car.mass.clone(),
                    car.c_lin.clone(),
                    car.k_lin.clone(),
                    scheme,
                    s.run.dt_s,
                )
                .map_err(|source| VehicleError::Integration { car: 0, source })?,
            )
        } else {
            None
        };
        Ok(Sks300Train {
            car,
            cars: cars.count(),
            kinematic: Kinematic::for_cars(s, cars),
            linear,
            scheme,
            newton: NewtonSettings {
                max_iterations: s.integration.newton_max_iterations,
                tolerance: s.integration.newton_tolerance,
                scale: 1e-3,
            },
            static_force_n: s.static_axle_load_n(),
        })
    }
}

impl Sks300Train {
    /// Car i's load vector (N) under the contact forces: on its wheelsets'
    /// DOFs, the contact pushing the wheel up (negative direction) less
    /// the static part that balances the preload.
    fn car_load(&self, forces: &[f64], i: usize) -> [f64; DOF] {
        let mut f = [0.0; DOF];
        for j in 0..4 {
            f[6 + j] = -(forces[4 * i + j] - self.static_force_n);
        }
        f
    }
}

impl VehicleModel for Sks300Train {
    type State = TrainState;

    fn wheel_count(&self) -> usize {
        4 * self.cars
    }
    fn car_count(&self) -> usize {
        self.cars
    }
    fn static_contact_forces(&self) -> Vec<f64> {
        vec![self.static_force_n; self.wheel_count()]
    }
    fn initial_state(&self) -> TrainState {
        TrainState {
            step: 0,
            contact_forces_n: self.static_contact_forces(),
            cars: (0..self.cars)
                .map(|_| CarState {
                    kin: Kinematics::zeros(DOF),
                    berg: vec![BergMemory::default(); self.car.berg.len()],
                })
                .collect(),
        }
    }

    fn advance(&self, committed: &TrainState, forces: &[f64]) -> Result<TrainState, VehicleError> {
        check_forces(self.wheel_count(), forces)?;
        let mut cars = Vec::with_capacity(self.cars);
        for (i, cs) in committed.cars.iter().enumerate() {
            let f = DVector::from_column_slice(&self.car_load(forces, i));
            let next = match &self.linear {
                Some(lin) => CarState {
                    kin: lin.step(&cs.kin, &f),
                    berg: Vec::new(),
                },
                None => {
                    let (kin, berg, _) = step_nonlinear(
                        &self.car,
                        self.scheme,
                        self.kinematic.dt_s,
                        &cs.kin,
                        &cs.berg,
                        &f,
                        self.newton,
                    )
                    .map_err(|source| VehicleError::Integration { car: i, source })?;
                    CarState { kin, berg }
                }
            };
            cars.push(next);
        }
        Ok(TrainState {
            step: committed.step + 1,
            cars,
            contact_forces_n: forces.to_vec(),
        })
    }

    /// As `advance`, in `out`'s storage where the cars are linear (no
    /// vector allocated a car: they were half a step's allocations).
    fn advance_into(
        &self,
        committed: &TrainState,
        forces: &[f64],
        out: &mut TrainState,
    ) -> Result<(), VehicleError> {
        let Some(lin) = &self.linear else {
            *out = self.advance(committed, forces)?;
            return Ok(());
        };
        check_forces(self.wheel_count(), forces)?;
        out.cars.truncate(self.cars);
        while out.cars.len() < self.cars {
            out.cars.push(CarState {
                kin: Kinematics::zeros(DOF),
                berg: Vec::new(),
            });
        }
        for (i, (cs, next)) in committed.cars.iter().zip(&mut out.cars).enumerate() {
            lin.step_into(&cs.kin, &self.car_load(forces, i), &mut next.kin);
            next.berg.clear();
        }
        out.step = committed.step + 1;
        out.contact_forces_n.clear();
        out.contact_forces_n.extend_from_slice(forces);
        Ok(())
    }

    fn wheels(&self, s: &TrainState) -> Vec<WheelState> {
        let mut w = Vec::with_capacity(self.wheel_count());
        for (i, c) in s.cars.iter().enumerate() {
            for j in 0..4 {
                w.push(WheelState {
                    x_m: self.kinematic.x(4 * i + j, s.step),
                    w_m: c.kin.u[6 + j],
                    v_ms: c.kin.v[6 + j],
                    prescribed_force_n: None,
                    assumed_force_n: s.contact_forces_n[4 * i + j],
                    compliance_m_per_n: 0.0,
                });
            }
        }
        w
    }

    fn car_accelerations(&self, s: &TrainState) -> Vec<CarAcceleration> {
        let lc = self.car.half_bogie_distance_m;
        s.cars
            .iter()
            .map(|c| CarAcceleration {
                centre_ms2: c.kin.a[0],
                front_ms2: c.kin.a[0] + lc * c.kin.a[1],
                rear_ms2: c.kin.a[0] - lc * c.kin.a[1],
            })
            .collect()
    }

    /// A car's four wheelsets respond to each other through its bogies.
    fn response_blocks(&self) -> Vec<(usize, usize)> {
        (0..self.cars).map(|i| (4 * i, 4)).collect()
    }
}
