//! The coupled crossing in one process: coupling convergence, determinism,
//! and that the rail ends and the special cases behave.
use super::*;

/// A short crossing: one car, 5 m approach and settling.
fn short(extra: &[&str]) -> Scenario {
    let mut o: Vec<String> = ["train.cars=1", "run.approach_m=5", "run.settling_m=5"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    o.extend(extra.iter().map(|s| s.to_string()));
    Scenario::load(None, &o).unwrap()
}

fn run(s: &Scenario) -> Summary {
    run_in_process(s, false, &mut |_, _| {}, &|| 0.0)
        .unwrap()
        .summary
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-30)
}

#[test]
fn identical_inputs_give_bit_identical_summaries() {
    let s = short(&[]);
    let a = run(&s);
    let b = run(&s);
    assert_eq!(a.deterministic(), b.deterministic());
    assert!(
        a.sperling_wz > 0.5,
        "a class-5 crossing is felt: {}",
        a.sperling_wz
    );
    assert!(a.coupling_unconverged_steps == 0);
    // A different seed is a different profile, hence a different ride.
    let c = run(&short(&["track.seed=2"]));
    assert_ne!(a.sperling_wz, c.sperling_wz);
}

#[test]
fn converged_run_is_independent_of_the_tolerance() {
    let loose = run(&short(&["coupling.tolerance=1e-6"]));
    let tight = run(&short(&[
        "coupling.tolerance=1e-10",
        "integration.newton_tolerance=1e-12",
    ]));
    assert!(tight.coupling_iterations_mean > loose.coupling_iterations_mean);
    // Forces converged to 1e-6 relative move the body by far less than that.
    for (a, b) in [
        (loose.sperling_wz, tight.sperling_wz),
        (loose.max_acc_ms2, tight.max_acc_ms2),
        (
            loose.bridge_midspan_max_deflection_m,
            tight.bridge_midspan_max_deflection_m,
        ),
    ] {
        assert!(rel(a, b) < 1e-5, "{a} vs {b}");
    }
}

#[test]
fn explicit_and_implicit_agree_at_small_dt() {
    // The explicit staggered scheme lags the contact force one step: an O(dt)
    // error that vanishes with dt. At dt = 5e-5 s (~100 steps per contact
    // period) the comfort indicators agree to 1%.
    let implicit = run(&short(&["run.dt_s=5e-5", "track.irregularity=6"]));
    let explicit = run(&short(&[
        "run.dt_s=5e-5",
        "track.irregularity=6",
        "coupling.max_iterations=1",
    ]));
    assert_eq!(explicit.coupling_iterations_max, 1);
    assert!(
        rel(explicit.sperling_wz, implicit.sperling_wz) < 0.01,
        "{} vs {}",
        explicit.sperling_wz,
        implicit.sperling_wz
    );
    assert!(rel(explicit.max_acc_ms2, implicit.max_acc_ms2) < 0.01);
    assert!(
        rel(
            explicit.bridge_midspan_max_deflection_m,
            implicit.bridge_midspan_max_deflection_m
        ) < 0.01
    );
}

#[test]
fn the_moving_window_does_not_change_the_ride() {
    // Solving only the rail within run.rail_margin_m (30 m) of the axles and
    // holding the rest at rest is the same physics as the rail ends above:
    // the rail's response has decayed long before 30 m. A settling run of
    // 40 m takes the wheels 40 m past the bridge while it still vibrates (the
    // window keeps the bridge's rail: held, it changed the bridge's maximum
    // acceleration by 3%), and the nonlinear elastically supported case
    // checks the cubic springs on the bridge. Measured on the 10-car default
    // crossing at 400 km/h: ≤ 1.5e-12 in all four.
    for extra in [
        &["run.settling_m=40"][..],
        &[
            "train.cars=2",
            "track.model=\"nonlinear\"",
            "bridge.support=\"elastic\"",
            "bridge.support_ratio=1.0",
        ][..],
    ] {
        let on = run(&short(extra));
        let off_args: Vec<&str> = extra
            .iter()
            .copied()
            .chain(["run.moving_window=false"])
            .collect();
        let off = run(&short(&off_args));
        for (name, a, b) in [
            ("W_z", on.sperling_wz, off.sperling_wz),
            ("max acc", on.max_acc_ms2, off.max_acc_ms2),
            (
                "deflection",
                on.bridge_midspan_max_deflection_m,
                off.bridge_midspan_max_deflection_m,
            ),
            (
                "bridge acc",
                on.bridge_midspan_max_acc_ms2,
                off.bridge_midspan_max_acc_ms2,
            ),
        ] {
            assert!(
                rel(a, b) < 1e-6,
                "{extra:?} {name}: window {a} vs whole rail {b}"
            );
        }
        assert_eq!(on.contact_losses, off.contact_losses);
    }
}

#[test]
fn rail_ends_do_not_disturb_the_result() {
    // Doubling the rail beyond the outermost wheelsets (30 m → 60 m each end)
    // must not change the ride: the rail's response decays within metres.
    let a = run(&short(&[]));
    let b = run(&short(&["run.rail_margin_m=60"]));
    assert!(
        rel(a.sperling_wz, b.sperling_wz) < 1e-6,
        "{} vs {}",
        a.sperling_wz,
        b.sperling_wz
    );
    assert!(rel(a.max_acc_ms2, b.max_acc_ms2) < 1e-6);
    assert!(
        rel(
            a.bridge_midspan_max_deflection_m,
            b.bridge_midspan_max_deflection_m
        ) < 1e-6
    );
}

#[test]
fn special_cases_of_figure_9_run() {
    // Rigid bridge: no bridge motion at all.
    let rigid = run(&short(&["bridge.rigid=true", "track.irregularity=smooth"]));
    assert_eq!(rigid.bridge_midspan_max_deflection_m, 0.0);
    assert!(
        rigid.sperling_wz > 0.0,
        "sleeper passing still excites the car"
    );
    // No track: the wheels run on the bridge beam; its deflection under one car
    // (four axle loads) is of the order of a static midspan load.
    let bare = run(&short(&[
        "track.present=false",
        "track.irregularity=smooth",
    ]));
    assert!(
        bare.bridge_midspan_max_deflection_m > 1e-4,
        "{}",
        bare.bridge_midspan_max_deflection_m
    );
    assert_eq!(bare.contact_losses, 0);
}

#[test]
fn every_vehicle_model_crosses() {
    for model in ["moving-force", "sprung-mass"] {
        let s = short(&[&format!("train.model={model}")]);
        let r = run(&s);
        assert_eq!(r.steps, s.run_steps());
        assert!(r.bridge_midspan_max_deflection_m > 1e-4);
        if model == "moving-force" {
            assert_eq!(r.max_acc_ms2, 0.0);
        } else {
            assert!(r.sperling_wz > 0.0);
        }
    }
    let rubber = run(&short(&["train.suspension=2"]));
    assert!(rubber.sperling_wz > 0.0);
}

#[test]
fn the_affine_response_saves_exchanges_without_changing_the_answer() {
    let tight = [
        "coupling.tolerance=1e-9",
        "integration.newton_tolerance=1e-11",
    ];
    let with = run(&short(&tight));
    let mut plain_o = tight.to_vec();
    plain_o.push("coupling.wheel_compliance=false");
    let plain = run(&short(&plain_o));
    assert!(
        with.coupling_iterations_mean < 0.7 * plain.coupling_iterations_mean,
        "{} vs {}",
        with.coupling_iterations_mean,
        plain.coupling_iterations_mean
    );
    // An exact (linear) vehicle: one exchange per step (the first of each
    // checkpointed segment serves two: the master looks a step ahead);
    // without the response every iteration asks the vehicle again.
    let steps = with.steps as f64;
    let segments = with.steps.div_ceil(500) as f64;
    assert_eq!(with.round_trips_per_step, (steps - segments) / steps);
    assert!(
        plain.round_trips_per_step >= 2.0,
        "{}",
        plain.round_trips_per_step
    );
    assert!(
        rel(with.sperling_wz, plain.sperling_wz) < 1e-5,
        "{} vs {}",
        with.sperling_wz,
        plain.sperling_wz
    );
    assert!(rel(with.max_acc_ms2, plain.max_acc_ms2) < 1e-5);
    assert!(
        rel(
            with.bridge_midspan_max_deflection_m,
            plain.bridge_midspan_max_deflection_m
        ) < 1e-5
    );
}

#[test]
fn softer_bridge_supports_deflect_more_and_nonlinear_track_runs() {
    // A smooth track isolates the bridge: the midspan deflection grows with
    // the support flexibility γ_sup (the supports themselves settle).
    let defl = |g: &str| {
        let mut o = vec!["track.irregularity=smooth".to_string()];
        if g != "0" {
            o.push("bridge.support=elastic".into());
            o.push(format!("bridge.support_ratio={g}"));
        }
        let o: Vec<&str> = o.iter().map(|s| s.as_str()).collect();
        run(&short(&o)).bridge_midspan_max_deflection_m
    };
    let (d0, d1, d2) = (defl("0"), defl("0.5"), defl("2.0"));
    assert!(d0 < d1 && d1 < d2, "{d0} < {d1} < {d2}");
    // The load-stiffening track crosses and differs from the linear one.
    let nl = run(&short(&[
        "track.model=nonlinear",
        "track.irregularity=smooth",
    ]));
    let li = run(&short(&["track.irregularity=smooth"]));
    assert!(nl.sperling_wz > 0.0 && nl.sperling_wz != li.sperling_wz);
}

/// The indicators a window must not change, pairwise relative differences.
fn worst_difference(a: &Summary, b: &Summary) -> f64 {
    [
        rel(a.sperling_wz, b.sperling_wz),
        rel(a.max_acc_ms2, b.max_acc_ms2),
        rel(
            a.bridge_midspan_max_deflection_m,
            b.bridge_midspan_max_deflection_m,
        ),
        rel(a.bridge_midspan_max_acc_ms2, b.bridge_midspan_max_acc_ms2),
    ]
    .into_iter()
    .fold(0.0, f64::max)
}

/// Coupling windows converge to the per-step answer: for the linear car
/// (exact response, one exchange per window) and the nonlinear Berg rubber
/// car (type 3: the equivalent linear response preconditions the
/// iteration). Both are converged to the coupling tolerance 1e-9 at every
/// step, so they agree to well within the 1e-6 bar; the steps of
/// the window and the last, shorter window (the run's steps are not a
/// multiple of 7 or 16) are all exercised.
#[test]
fn windows_converge_to_the_per_step_answer() {
    for suspension in ["1", "3"] {
        let base = [
            format!("train.suspension={suspension}"),
            "coupling.tolerance=1e-9".to_string(),
            "integration.newton_tolerance=1e-11".to_string(),
        ];
        let at = |k: usize| {
            let mut o: Vec<String> = base.to_vec();
            o.push(format!("coupling.window_steps={k}"));
            let o: Vec<&str> = o.iter().map(|s| s.as_str()).collect();
            run(&short(&o))
        };
        let one = at(1);
        assert_eq!(one.coupling_unconverged_steps, 0);
        assert!(one.steps % 7 != 0 && one.steps % 16 != 0, "{}", one.steps);
        for k in [7, 16] {
            let w = at(k);
            assert_eq!(w.steps, one.steps);
            assert_eq!(w.coupling_unconverged_steps, 0, "K = {k}");
            let d = worst_difference(&w, &one);
            assert!(d < 1e-6, "type {suspension}, K = {k}: {d:e}");
            let windows = one.steps.div_ceil(k as u64) as f64;
            let exchanges = w.round_trips_per_step * w.steps as f64;
            if suspension == "1" {
                // Exact: one exchange per window (the first of each
                // checkpointed segment, 500 steps rounded up to windows, serves two).
                let span = 500u64.div_ceil(k as u64) * k as u64;
                let segments = one.steps.div_ceil(span) as f64;
                assert!(
                    (exchanges - (windows - segments)).abs() < 1e-6,
                    "K = {k}: {exchanges} vs {}",
                    windows - segments
                );
            } else {
                // Iterated, and the exchanges per window grow slowly with K:
                // at least K/3 times fewer per step than per-step coupling.
                assert!(exchanges > windows, "K = {k}: {exchanges}");
                assert!(
                    w.round_trips_per_step < 3.0 * one.round_trips_per_step / k as f64,
                    "K = {k}: {} vs {} per step",
                    w.round_trips_per_step,
                    one.round_trips_per_step
                );
            }
        }
    }
}

/// A vehicle that offers no affine response (a model that implements
/// neither windows' response nor compliance) still gives the right answer,
/// with more exchanges.
#[test]
fn a_vehicle_without_a_response_gives_the_same_answer() {
    use railcosim_coupling::{AffineResponse, CarAcceleration, ParticipantError, WheelState};
    struct Plain(Box<dyn VehicleParticipant>);
    impl VehicleParticipant for Plain {
        fn name(&self) -> String {
            self.0.name()
        }
        fn wheel_count(&self) -> usize {
            self.0.wheel_count()
        }
        fn car_count(&self) -> usize {
            self.0.car_count()
        }
        fn static_contact_forces(&self) -> Vec<f64> {
            self.0.static_contact_forces()
        }
        fn committed_wheels(&self) -> Vec<WheelState> {
            self.0.committed_wheels()
        }
        fn response(&self) -> Option<AffineResponse> {
            None
        }
        fn begin_advance(
            &mut self,
            f: &[Vec<f64>],
        ) -> Result<Option<Vec<Vec<WheelState>>>, ParticipantError> {
            self.0.begin_advance(f)
        }
        fn begin_commit(&mut self, f: Option<&[Vec<f64>]>) -> Result<(), ParticipantError> {
            self.0.begin_commit(f)
        }
        fn finish_commit(&mut self) -> Result<Vec<Vec<CarAcceleration>>, ParticipantError> {
            self.0.finish_commit()
        }
    }
    for k in [1, 5] {
        let s = short(&[
            "coupling.tolerance=1e-9",
            "integration.newton_tolerance=1e-11",
            &format!("coupling.window_steps={k}"),
        ]);
        let with = run(&s);
        let v = railcosim_vehicle::build(&s).unwrap();
        let plain = drive(&s, vec![Box::new(Plain(v))], false, &mut |_, _| {}, &|| 0.0)
            .unwrap()
            .summary;
        assert_eq!(plain.coupling_unconverged_steps, 0, "K = {k}");
        let d = worst_difference(&plain, &with);
        assert!(d < 1e-6, "K = {k}: {d:e}");
        assert!(
            plain.round_trips_per_step > with.round_trips_per_step,
            "K = {k}"
        );
    }
}

/// Issue 29: a run's failure reaches its launcher typed; the kind follows
/// the variant, and the participant and step travel with it.
#[test]
fn a_run_error_becomes_the_failure_of_its_variant() {
    use railcosim_coupling::ParticipantError;
    use railcosim_msgs::node_to_launcher::FailureKind;
    let who = "vehicle sks300, cars 1-10";
    let at = |source: ParticipantError| {
        RunError::Coupling(CouplingError::Participant {
            step: 208,
            iteration: 1,
            source,
        })
    };
    let cases = [
        (
            at(ParticipantError::Lost {
                participant: who.into(),
                at: "step 208, iteration 1".into(),
            }),
            FailureKind::Lost,
            true,
        ),
        (
            at(ParticipantError::NoAnswer {
                participant: who.into(),
                at: "step 208, iteration 1".into(),
                timeout_s: 5.0,
                last_refusal: Some("a malformed wheels".into()),
            }),
            FailureKind::NoAnswer,
            true,
        ),
        (
            at(ParticipantError::WrongAnswer {
                participant: who.into(),
                at: "step 208, iteration 1".into(),
                why: "NaN".into(),
            }),
            FailureKind::WrongAnswer,
            false,
        ),
        (
            at(ParticipantError::model(who, "singular")),
            FailureKind::Model,
            false,
        ),
        (
            at(ParticipantError::Transport {
                participant: who.into(),
                message: "closed".into(),
            }),
            FailureKind::Transport,
            false,
        ),
    ];
    for (e, kind, lost) in cases {
        let f = e.failure("track-bridge-node");
        assert_eq!(f.kind, kind, "{e}");
        assert_eq!(e.node_lost(), lost, "{e}");
        assert_eq!(f.participant.as_deref(), Some(who));
        assert_eq!(f.step, Some(208));
        assert_eq!(f.node, "track-bridge-node");
        assert_eq!(f.message.matches(who).count(), 1, "{}", f.message);
    }
    let r = RunError::Coupling(CouplingError::Response {
        vehicle: who.into(),
        reason: "off".into(),
    });
    assert_eq!(r.failure("n").kind, FailureKind::Model);
    assert!(!r.node_lost());
    assert_eq!(
        RunError::Resume("x".into()).failure("n").kind,
        FailureKind::BadInput
    );
}
