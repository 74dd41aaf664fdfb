//! The coupling master against a closed form: a sprung mass on a wheel
//! (the vehicle) running over a rail mass on a spring (the track), linked by
//! a linear contact spring and excited by a sinusoidal roughness. Solved
//! monolithically — one Newmark step of the 3-DOF system — it is the answer
//! the co-simulation must converge to: with the vehicle's exact affine
//! response, in windows, with the lookahead, and without any response.

use super::*;

const DT: f64 = 1e-3;
/// Masses (kg), stiffnesses (N/m), damping (N·s/m): a light vehicle on a
/// soft rail, so that the coupling matters (the contact spring is as stiff
/// as the rail's and the wheel's step stiffness).
const MS: f64 = 400.0;
const MW: f64 = 100.0;
const MR: f64 = 50.0;
const KS: f64 = 4e5;
const CS: f64 = 2e3;
const KC: f64 = 2e8;
const KR: f64 = 5e7;
const F0: f64 = 1e4;
const STEPS: usize = 300;

fn roughness(step: u64) -> f64 {
    let t = step as f64 * DT;
    2e-4 * (2.0 * std::f64::consts::PI * 23.0 * t).sin()
}

/// Newmark (average acceleration) coefficients a0, a1 for DT.
fn a0() -> f64 {
    4.0 / (DT * DT)
}
fn a1() -> f64 {
    2.0 / DT
}

/// Solve the dense system `a x = b` (Gaussian elimination, small n).
fn solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Vec<f64> {
    let n = b.len();
    for i in 0..n {
        let p = (i..n)
            .max_by(|&x, &y| a[x][i].abs().total_cmp(&a[y][i].abs()))
            .unwrap();
        a.swap(i, p);
        b.swap(i, p);
        for r in i + 1..n {
            let f = a[r][i] / a[i][i];
            for c in i..n {
                a[r][c] -= f * a[i][c];
            }
            b[r] -= f * b[i];
        }
    }
    let mut x = vec![0.0; n];
    for i in (0..n).rev() {
        let s: f64 = (i + 1..n).map(|c| a[i][c] * x[c]).sum();
        x[i] = (b[i] - s) / a[i][i];
    }
    x
}

/// One Newmark step of M ü + C u̇ + K u = f from (u, v, a).
#[allow(clippy::type_complexity)]
fn newmark(
    m: &[f64],
    c: &[Vec<f64>],
    k: &[Vec<f64>],
    (u, v, a): (&[f64], &[f64], &[f64]),
    f: &[f64],
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let n = u.len();
    let mut eff = vec![vec![0.0; n]; n];
    let mut rhs = f.to_vec();
    for i in 0..n {
        for j in 0..n {
            eff[i][j] = k[i][j] + a1() * c[i][j] + if i == j { a0() * m[i] } else { 0.0 };
            rhs[i] += c[i][j] * (a1() * u[j] + v[j]);
        }
        rhs[i] += m[i] * (a0() * u[i] + 4.0 / DT * v[i] + a[i]);
    }
    let un = solve(eff, rhs);
    let an: Vec<f64> = (0..n)
        .map(|i| a0() * (un[i] - u[i]) - 4.0 / DT * v[i] - a[i])
        .collect();
    let vn: Vec<f64> = (0..n).map(|i| v[i] + 0.5 * DT * (a[i] + an[i])).collect();
    (un, vn, an)
}

/// The monolithic answer: contact forces of every step.
fn monolithic() -> Vec<f64> {
    let m = [MS, MW, MR];
    let k = vec![
        vec![KS, -KS, 0.0],
        vec![-KS, KS + KC, -KC],
        vec![0.0, -KC, KC + KR],
    ];
    let c = vec![vec![CS, -CS, 0.0], vec![-CS, CS, 0.0], vec![0.0; 3]];
    let (mut u, mut v, mut a) = (vec![0.0; 3], vec![0.0; 3], vec![0.0; 3]);
    let mut out = Vec::new();
    for n in 1..=STEPS as u64 {
        let r = roughness(n);
        // The contact spring sees u_w − u_r − r: its roughness term moves to the right.
        let f = [0.0, KC * r, -KC * r];
        (u, v, a) = newmark(&m, &c, &k, (&u, &v, &a), &f);
        out.push(F0 + KC * (u[1] - u[2] - r));
    }
    out
}

/// The vehicle: sprung mass over the wheel, the contact force on the wheel.
struct Vehicle {
    committed: (Vec<f64>, Vec<f64>, Vec<f64>),
    pending: Vec<(Vec<f64>, Vec<f64>, Vec<f64>)>,
    cars: Option<Vec<Vec<CarAcceleration>>>,
    response: Option<AffineResponse>,
}

impl Vehicle {
    fn new(offer: bool, lags: usize) -> Self {
        Self::with_error(offer, lags, 1.0)
    }

    /// With its response scaled by `wrong` (1: the true one).
    fn with_error(offer: bool, lags: usize, wrong: f64) -> Self {
        let mut v = Vehicle {
            committed: (vec![0.0; 2], vec![0.0; 2], vec![0.0; 2]),
            pending: Vec::new(),
            cars: None,
            response: None,
        };
        if offer {
            // Measured as a user's model would: the impulse response from rest.
            let rest = vec![F0];
            let kick = vec![F0 + 1000.0];
            let mut forces = vec![kick];
            forces.extend(std::iter::repeat_n(rest, lags - 1));
            let h = v
                .run(&forces)
                .iter()
                .map(|s| wrong * s.0[1] / 1000.0)
                .collect();
            v.response = Some(AffineResponse {
                exact: true,
                lags,
                blocks: vec![ResponseBlock {
                    first: 0,
                    wheels: 1,
                    compliance_m_per_n: h,
                }],
            });
        }
        v
    }

    fn run(&self, forces: &[Vec<f64>]) -> Vec<(Vec<f64>, Vec<f64>, Vec<f64>)> {
        let m = [MS, MW];
        let k = vec![vec![KS, -KS], vec![-KS, KS]];
        let c = vec![vec![CS, -CS], vec![-CS, CS]];
        let mut s = self.committed.clone();
        forces
            .iter()
            .map(|f| {
                s = newmark(&m, &c, &k, (&s.0, &s.1, &s.2), &[0.0, -(f[0] - F0)]);
                s.clone()
            })
            .collect()
    }
}

impl VehicleParticipant for Vehicle {
    fn name(&self) -> String {
        "test vehicle".into()
    }
    fn wheel_count(&self) -> usize {
        1
    }
    fn car_count(&self) -> usize {
        1
    }
    fn static_contact_forces(&self) -> Vec<f64> {
        vec![F0]
    }
    fn committed_wheels(&self) -> Vec<WheelState> {
        vec![WheelState::default()]
    }
    fn response(&self) -> Option<AffineResponse> {
        self.response.clone()
    }
    fn begin_advance(
        &mut self,
        f: &[Vec<f64>],
    ) -> Result<Option<Vec<Vec<WheelState>>>, ParticipantError> {
        self.pending = self.run(f);
        Ok(Some(
            self.pending
                .iter()
                .zip(f)
                .map(|(s, f)| {
                    vec![WheelState {
                        w_m: s.0[1],
                        v_ms: s.1[1],
                        assumed_force_n: f[0],
                        ..WheelState::default()
                    }]
                })
                .collect(),
        ))
    }
    fn begin_commit(&mut self, f: Option<&[Vec<f64>]>) -> Result<(), ParticipantError> {
        if let Some(f) = f {
            self.pending = self.run(f);
        }
        self.committed = self.pending.last().cloned().expect("a prediction");
        self.cars = Some(
            self.pending
                .drain(..)
                .map(|s| {
                    vec![CarAcceleration {
                        centre_ms2: s.2[0],
                        ..CarAcceleration::default()
                    }]
                })
                .collect(),
        );
        Ok(())
    }
    fn finish_commit(&mut self) -> Result<Vec<Vec<CarAcceleration>>, ParticipantError> {
        Ok(self.cars.take().expect("a commit"))
    }
}

/// The track: the rail mass on its spring, the contact spring to the wheel
/// taken with the wheel's compliance c: F − F0 = KC (w + c (F − F_a) − u_r − r).
#[derive(Clone, Default)]
struct Track {
    step: u64,
    committed: (f64, f64, f64),
    pending: Option<(f64, f64, f64)>,
    marked: Option<(u64, (f64, f64, f64))>,
}

impl TrackParticipant for Track {
    fn name(&self) -> String {
        "test track".into()
    }
    fn solve(&mut self, wheels: &[WheelState]) -> Result<Vec<f64>, ParticipantError> {
        let w = &wheels[0];
        let (u, v, a) = self.committed;
        let keff = KR + a0() * MR;
        let hist = MR * (a0() * u + 4.0 / DT * v + a);
        // u_r = (ΔF + hist)/keff; ΔF = KC (w − c F_a + c F0 + c ΔF − u_r − r).
        let c = w.compliance_m_per_n;
        let r = roughness(self.step + 1);
        let df = KC * (w.w_m - c * (w.assumed_force_n - F0) - hist / keff - r)
            / (1.0 - KC * c + KC / keff);
        let un = (df + hist) / keff;
        let an = a0() * (un - u) - 4.0 / DT * v - a;
        self.pending = Some((un, v + 0.5 * DT * (a + an), an));
        Ok(vec![F0 + df])
    }
    fn commit(&mut self) -> Result<TrackReport, ParticipantError> {
        self.committed = self.pending.take().expect("a solve");
        self.step += 1;
        Ok(TrackReport::default())
    }
    fn mark(&mut self) {
        self.marked = Some((self.step, self.committed));
    }
    fn rewind(&mut self) {
        if let Some((step, st)) = self.marked {
            if step != self.step {
                self.step = step;
                self.committed = st;
                self.pending = None;
            }
        }
    }
}

fn cosim(k: usize, offer: bool) -> (Vec<f64>, u64) {
    let settings = CouplingSettings {
        max_iterations: 100,
        tolerance: 1e-13,
        relaxation: RelaxationKind::Aitken,
        relaxation_factor: 0.5,
        window_steps: k,
        use_response: true,
    };
    let vehicles: Vec<Box<dyn VehicleParticipant>> = vec![Box::new(Vehicle::new(offer, 2 * k))];
    let mut m = Master::new(Track::default(), vehicles, settings, vec![F0]).unwrap();
    let mut forces = Vec::new();
    let mut exchanges = 0;
    m.run(STEPS as u64, &mut |w| {
        for r in w {
            forces.push(r.contact_forces_n[0]);
            exchanges += r.exchanges as u64;
        }
    })
    .unwrap();
    (forces, exchanges)
}

/// The co-simulation equals the monolithic Newmark solution of the coupled
/// system (the same discrete equations, split): with an exact response
/// after one exchange per window (the lookahead included), without one
/// after relaxed iterations. Tolerance: 1e-9 of the force range — the
/// split only reorders the arithmetic (rounding ~1e-14) and the iterated
/// cases stop at a force change of 1e-13 relative.
#[test]
fn the_coupled_answer_is_the_monolithic_one() {
    let exact = monolithic();
    let range = exact.iter().map(|f| (f - F0).abs()).fold(0.0, f64::max);
    assert!(
        range > 0.1 * F0,
        "the roughness excites the contact: {range}"
    );
    for (k, offer) in [(1, true), (4, true), (25, true), (1, false), (4, false)] {
        let (f, exchanges) = cosim(k, offer);
        assert_eq!(f.len(), STEPS);
        let worst = f
            .iter()
            .zip(&exact)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(
            worst <= 1e-9 * range,
            "K = {k}, response {offer}: {worst:e} N off"
        );
        let windows = STEPS.div_ceil(k) as u64;
        if offer {
            // One exchange per window; the first serves two (the lookahead).
            assert_eq!(exchanges, windows - 1, "K = {k}");
        } else {
            assert!(exchanges > 2 * windows, "K = {k}: {exchanges}");
        }
    }
}

/// A vehicle that says its response is exact when it is 1% off is caught at
/// the first answer that shows it (the lookahead's overlapping window), with
/// its name and the step: committing it under the forces converged against
/// a wrong response would change the answer (here it diverges).
#[test]
fn a_response_that_is_not_exact_is_refused() {
    let settings = CouplingSettings {
        max_iterations: 100,
        tolerance: 1e-13,
        relaxation: RelaxationKind::Aitken,
        relaxation_factor: 0.5,
        window_steps: 1,
        use_response: true,
    };
    let vehicles: Vec<Box<dyn VehicleParticipant>> =
        vec![Box::new(Vehicle::with_error(true, 2, 0.99))];
    let mut m = Master::new(Track::default(), vehicles, settings, vec![F0]).unwrap();
    let e = m.run(STEPS as u64, &mut |_| {}).unwrap_err().to_string();
    assert!(
        e.starts_with("test vehicle: its affine response is unusable: it says its response is exact, but at step 2 wheelset 0 moved"),
        "{e}"
    );
}

/// The exactness check's scale follows the sizes the response sums (issue
/// 34), not the wheel's displacement alone; it still catches a vehicle
/// whose response is a millionth off, at windows of 10 steps, while the
/// true response passes at the same windows.
#[test]
fn a_response_a_millionth_off_is_refused() {
    let settings = CouplingSettings {
        max_iterations: 100,
        tolerance: 1e-13,
        relaxation: RelaxationKind::Aitken,
        relaxation_factor: 0.5,
        window_steps: 10,
        use_response: true,
    };
    let run = |wrong: f64| {
        let vehicles: Vec<Box<dyn VehicleParticipant>> =
            vec![Box::new(Vehicle::with_error(true, 20, wrong))];
        let mut m = Master::new(Track::default(), vehicles, settings, vec![F0]).unwrap();
        m.run(STEPS as u64, &mut |_| {}).map_err(|e| e.to_string())
    };
    run(1.0).unwrap();
    let e = run(1.0 - 1e-6).unwrap_err();
    assert!(
        e.starts_with(
            "test vehicle: its affine response is unusable: it says its response is exact"
        ),
        "{e}"
    );
}

/// Issue 29: only a node that died or hung may be brought back (a restart,
/// a rejoin); each variant is decided by what it is, not by its wording.
#[test]
fn only_a_lost_or_silent_participant_counts_as_a_lost_node() {
    let p = || "vehicle sks300, cars 1-10".to_string();
    let cases = [
        (
            ParticipantError::Lost {
                participant: p(),
                at: "step 3".into(),
            },
            true,
        ),
        (
            ParticipantError::NoAnswer {
                participant: p(),
                at: "step 3".into(),
                timeout_s: 5.0,
                last_refusal: None,
            },
            true,
        ),
        (
            ParticipantError::WrongAnswer {
                participant: p(),
                at: "step 3".into(),
                why: "2 wheels for 4".into(),
            },
            false,
        ),
        (ParticipantError::model(p(), "diverged"), false),
        (
            ParticipantError::Transport {
                participant: p(),
                message: "closed".into(),
            },
            false,
        ),
        (ParticipantError::out_of_order(p(), "no advance"), false),
    ];
    for (e, lost) in cases {
        assert_eq!(e.node_lost(), lost, "{e:?}");
        assert_eq!(e.participant(), p());
        // Named once, at the start.
        let text = e.to_string();
        assert!(text.starts_with(&p()), "{text}");
        assert_eq!(text.matches(&p()).count(), 1, "{text}");
    }
}
