use crate::description::{guid, model_description, Layout, Role};
use crate::instance::{Instance, InstanceError};
use railcosim_scenario::Scenario;

fn two_cars() -> Scenario {
    let mut s = Scenario::default_scenario();
    s.train.cars = 2;
    s
}

fn instance(s: &Scenario) -> Instance {
    Instance::new(&s.to_toml_string(), &guid(s)).unwrap()
}

/// An instance through initialisation, ready to step.
fn initialised(s: &Scenario) -> Instance {
    let mut i = instance(s);
    i.enter_initialisation().unwrap();
    i.exit_initialisation().unwrap();
    i
}

#[test]
fn the_model_description_declares_the_interface_of_docs_fmi_md() {
    let s = two_cars();
    let md = fmi_rs::model_description::fmi2::ModelDescription::from_string(&model_description(&s))
        .unwrap();
    let cs = md.coSimulation.as_ref().unwrap();
    assert!(cs.canGetAndSetFMUstate && !cs.canHandleVariableCommunicationStepSize);
    let names: Vec<&str> = md.modelVariables.iter().map(|v| v.name.as_str()).collect();
    // W = 8 wheelsets, C = 2 cars: 5 wheel roles and 3 car roles.
    for (base, n) in [
        ("contact_force_n", 8),
        ("wheel_x_m", 8),
        ("wheel_w_m", 8),
        ("wheel_v_ms", 8),
        ("static_contact_force_n", 8),
        ("car_centre_acc_ms2", 2),
        ("car_front_acc_ms2", 2),
        ("car_rear_acc_ms2", 2),
    ] {
        for j in 1..=n {
            assert!(
                names.contains(&format!("{base}[{j}]").as_str()),
                "{base}[{j}]"
            );
        }
        assert!(!names.contains(&format!("{base}[{}]", n + 1).as_str()));
    }
    assert!(names.contains(&"run.speed_kmh") && names.contains(&"train.car.body_mass_kg"));
    // Value references are the layout's, one per variable.
    let layout = Layout::of(&s);
    for v in &md.modelVariables {
        assert!(layout.role(v.valueReference).is_some(), "{}", v.name);
    }
    assert_eq!(md.modelVariables.len(), layout.len());
    assert_eq!(
        layout.role(layout.vr(Role::WheelW, 3)),
        Some((Role::WheelW, 3))
    );
}

#[test]
fn the_instance_keeps_the_fmi_order_of_calls() {
    let s = two_cars();
    let mut i = instance(&s);
    let dt = s.run.dt_s;
    assert!(matches!(
        i.do_step(0.0, dt),
        Err(InstanceError::State { .. })
    ));
    i.enter_initialisation().unwrap();
    i.exit_initialisation().unwrap();
    let speed = Layout::of(&s).vr(Role::Parameter(0), 0);
    assert!(matches!(
        i.set_real(speed, 250.0),
        Err(InstanceError::NotSettable { .. })
    ));
    assert!(matches!(
        i.do_step(0.0, 2.0 * dt),
        Err(InstanceError::StepSize { .. })
    ));
    assert!(matches!(
        i.do_step(5.0 * dt, dt),
        Err(InstanceError::Time { .. })
    ));
    i.do_step(0.0, dt).unwrap();
    assert!(Instance::new(&s.to_toml_string(), "another").is_err());
}

#[test]
fn a_restored_state_steps_to_the_same_bits() {
    let s = two_cars();
    let mut i = initialised(&s);
    let l = Layout::of(&s);
    let dt = s.run.dt_s;
    let kick = l.vr(Role::ContactForce, 1);
    i.set_real(kick, 150e3).unwrap();
    i.do_step(0.0, dt).unwrap();
    let saved = i.save().unwrap();
    let outputs: Vec<u32> = (0..l.len() as u32).collect();
    let run = |i: &mut Instance| {
        for n in 1..20u64 {
            i.do_step(n as f64 * dt, dt).unwrap();
        }
        let mut v = vec![0.0; outputs.len()];
        i.get_reals(&outputs, &mut v).unwrap();
        v
    };
    let first = run(&mut i);
    i.restore(&saved).unwrap();
    let again = run(&mut i);
    assert_eq!(
        first.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
        again.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
    );
    // The kicked wheelset moved: the comparison is not of zeros.
    assert!(first[l.vr(Role::WheelW, 1) as usize] != 0.0);
}

#[test]
fn the_speed_parameter_sets_the_wheels_kinematics() {
    // x_j(n) = x_j(0) + v · n · dt (docs/model.md): after 100 steps at a
    // speed set as a parameter, every wheel has moved v · 100 · dt.
    let s = two_cars();
    let mut i = instance(&s);
    let l = Layout::of(&s);
    i.set_real(l.vr(Role::Parameter(0), 0), 200.0).unwrap();
    i.enter_initialisation().unwrap();
    i.exit_initialisation().unwrap();
    let x0 = i.get_real(l.vr(Role::WheelX, 0)).unwrap();
    for n in 0..100u64 {
        i.do_step(n as f64 * s.run.dt_s, s.run.dt_s).unwrap();
    }
    let x = i.get_real(l.vr(Role::WheelX, 0)).unwrap();
    let want = 200.0 / 3.6 * 100.0 * s.run.dt_s;
    assert!(((x - x0) - want).abs() < 1e-9, "{} vs {want}", x - x0);
}

#[test]
fn a_serialized_state_restores_to_the_same_bits_and_garbage_is_refused() {
    let s = two_cars();
    let mut i = initialised(&s);
    let l = Layout::of(&s);
    let dt = s.run.dt_s;
    i.set_real(l.vr(Role::ContactForce, 2), 150e3).unwrap();
    for n in 0..10u64 {
        i.do_step(n as f64 * dt, dt).unwrap();
    }
    let bytes = i.serialize(&i.save().unwrap()).unwrap();
    let w = l.vr(Role::WheelW, 2);
    let go = |i: &mut Instance| {
        for n in 10..30u64 {
            i.do_step(n as f64 * dt, dt).unwrap();
        }
        i.get_real(w).unwrap().to_bits()
    };
    let first = go(&mut i);
    let back = i.deserialize(&bytes).unwrap();
    i.restore(&back).unwrap();
    assert_eq!(go(&mut i), first);
    assert!(i.deserialize(&bytes[..bytes.len() - 1]).is_err());
    assert!(i.deserialize(b"not a state").is_err());
    let mut longer = bytes.clone();
    longer.push(0);
    assert!(i.deserialize(&longer).is_err());
}
