use super::super::TrackBridge;
use railcosim_coupling::WheelState;
use railcosim_scenario::Scenario;

/// A one-car train of rigid wheels rolling onto the bridge: the forces
/// of Newton on the contact forces against the global iterations at a
/// tolerance 1e4 below the default, step by step, on the linear track
/// and on the nonlinear one (contact_cubic.rs).
fn contacts_against_global_iterations(track: &str) {
    let run = |contact: bool| {
        let o: Vec<String> = [
            "train.cars=1",
            "run.approach_m=2",
            "integration.newton_tolerance=1e-12",
            &format!("integration.contact_newton={contact}"),
            &format!("track.model={track}"),
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let s = Scenario::load(None, &o).unwrap();
        let p = s.static_axle_load_n();
        let x0 = s.front_axle_start_m();
        let mut wheels: Vec<WheelState> = s
            .axle_offsets_m()
            .iter()
            .map(|o| WheelState {
                x_m: x0 - o,
                // A wheelset's step compliance, as a vehicle's response
                // gives it (the unsprung mass m's, ~−β Δt²/m ≈ −2e-11
                // m/N here; ten times that to weigh): the wheel gives
                // way under the change of its force.
                compliance_m_per_n: -2e-10,
                assumed_force_n: p,
                ..Default::default()
            })
            .collect();
        let mut tb = TrackBridge::new(&s, &wheels, &[p; 4]).unwrap();
        let dx = s.run.speed_ms() * s.run.dt_s;
        let mut out = Vec::new();
        for step in 0..500 {
            for w in wheels.iter_mut() {
                w.x_m += dx;
                // A wheel that moves a little between two requests.
                w.w_m = 1e-5 * (0.05 * step as f64).sin();
            }
            tb.solve(&wheels).unwrap();
            let mut second = wheels.clone();
            second[1].w_m += 2e-6;
            let f = tb.solve(&second).unwrap();
            tb.commit().unwrap();
            out.push(f);
        }
        let path = if track == "linear" {
            tb.rail.is_some()
        } else {
            tb.cubic_step.is_some()
        };
        assert_eq!(path, contact, "the path taken");
        assert!(tb.cache.is_some() != contact, "the global iterations");
        if contact && track == "linear" {
            // The columns kept across the window's moves are fresh ones,
            // bit for bit: the factor's rows there are the same bits
            // (what a resumed run, which starts with none, relies on).
            let rail = tb.rail.as_ref().unwrap();
            let cols = tb.columns.borrow();
            assert!(cols.iter().count() >= 8, "{} columns", cols.iter().count());
            for (d, c) in cols.iter() {
                let mut fresh = railcosim_dynamics::ForwardColumn::default();
                rail.forward_sparse(&[(d, 1.0)], &mut fresh);
                assert_eq!(c.start, fresh.start);
                for (a, b) in c.values.iter().zip(&fresh.values) {
                    assert_eq!(a.to_bits(), b.to_bits(), "DOF {d}: {a} vs {b}");
                }
            }
        }
        (out, p, wheels[0].x_m)
    };
    let ((on, p, x), (global, ..)) = (run(true), run(false));
    // The front wheel ends 14 m onto the bridge: its modes are in play.
    assert!(x > 10.0, "{x}");
    for (step, (a, b)) in on.iter().zip(&global).enumerate() {
        for (j, (fa, fb)) in a.iter().zip(b).enumerate() {
            // Both converge far below 1e-10 of the axle load; the
            // difference is their iteration errors.
            assert!(
                (fa - fb).abs() <= 1e-9 * p,
                "{track} track, step {step} wheel {j}: {fa} vs {fb}"
            );
        }
    }
}

#[test]
fn newton_on_the_contacts_gives_the_global_iterations_forces() {
    contacts_against_global_iterations("linear");
}

#[test]
fn the_nonlinear_tracks_passes_give_the_global_iterations_forces() {
    contacts_against_global_iterations("nonlinear");
}
