use super::*;
use crate::env::table::find;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

#[test]
fn the_table_reads_and_writes_every_field() {
    let mut p = AcrobotParams::default();
    for (i, spec) in PARAMS.iter().enumerate() {
        let v = 20.0 + i as f64;
        (spec.set)(&mut p, v);
        assert_eq!((spec.get)(&p), v, "{}", spec.name);
    }
    let d = AcrobotParams::default();
    for spec in &PARAMS {
        assert_ne!((spec.get)(&p), (spec.get)(&d), "{}", spec.name);
    }
    let names: Vec<&str> = PARAMS.iter().map(|s| s.name).collect();
    let json = serde_json::to_value(d).unwrap();
    let keys: Vec<&str> = json
        .as_object()
        .unwrap()
        .keys()
        .map(|k| k.as_str())
        .collect();
    assert_eq!(names, keys, "the table lists the struct's fields in order");
}

#[test]
fn invalid_parameters_name_their_field() {
    for (field, value) in [
        ("link_mass_1", -1.0),
        ("link_mass_2", 0.0),
        ("link_length_1", 0.0),
        ("link_com_pos_2", -0.5),
        ("link_moi", 0.0),
        ("dt", 0.0),
        ("max_vel_1", 0.0),
        ("max_vel_2", f64::INFINITY),
        ("max_steps", 0.0),
    ] {
        let mut p = AcrobotParams::default();
        (find(&PARAMS, field).unwrap().set)(&mut p, value);
        assert_eq!(Acrobot::new(p).unwrap_err().field, field);
    }
    let p = AcrobotParams {
        init_theta_dot_low: 0.2,
        ..Default::default()
    };
    assert_eq!(Acrobot::new(p).unwrap_err().field, "init_theta_dot_low");
}

#[test]
fn actions_are_gymnasiums_indices() {
    for i in 0..3 {
        assert_eq!(Action::from_index(i).unwrap().index(), i);
    }
    assert_eq!(Action::from_index(3), None);
    assert_eq!(Action::Minus.torque(), -1.0);
    assert_eq!(Action::Plus.torque(), 1.0);
}

/// At rest hanging down with no torque nothing moves; a torque turns the links opposite
/// ways (the second link's reaction).
#[test]
fn rest_is_an_equilibrium_and_torque_acts_at_the_joint() {
    let mut env = Acrobot::new(AcrobotParams::default()).unwrap();
    env.set_state([0.0; 4]);
    let s = env.step(Action::Zero);
    // Not exactly still: Gymnasium's cos(−π/2) is 6e-17, not 0.
    assert!(
        env.state().iter().all(|v| v.abs() < 1e-14),
        "{:?}",
        env.state()
    );
    assert_eq!(s.reward, -1.0);
    env.set_state([0.0; 4]);
    env.step(Action::Plus);
    let [_, _, w1, w2] = env.state();
    assert!(w2 > 0.0 && w1 < 0.0, "{w1} {w2}");
}

#[test]
fn the_second_links_length_changes_nothing() {
    let mut a = Acrobot::new(AcrobotParams::default()).unwrap();
    let mut b = Acrobot::new(AcrobotParams {
        link_length_2: 3.0,
        ..Default::default()
    })
    .unwrap();
    a.set_state([0.5, -1.0, 2.0, -3.0]);
    b.set_state([0.5, -1.0, 2.0, -3.0]);
    for t in 0..50 {
        let act = Action::from_index(t % 3).unwrap();
        assert_eq!(a.step(act), b.step(act), "step {t}");
    }
}

#[test]
fn wraps_angles_and_clips_velocities() {
    assert_eq!(wrap(PI + 0.5, -PI, PI), PI + 0.5 - 2.0 * PI);
    assert_eq!(wrap(-PI - 0.5, -PI, PI), -PI - 0.5 + 2.0 * PI);
    assert_eq!(wrap(7.5, -PI, PI), 7.5 - 2.0 * PI);
    assert_eq!(
        wrap(13.0, -PI, PI),
        13.0 - 2.0 * PI - 2.0 * PI,
        "one turn at a time"
    );
    assert_eq!(wrap(PI, -PI, PI), PI, "the bounds are inside");
    assert!(wrap(f64::NAN, -PI, PI).is_nan());
    assert_eq!(wrap(f64::INFINITY, -PI, PI), f64::INFINITY);
    let far = wrap(1e12, -PI, PI);
    assert!((-PI..=PI).contains(&far));
    assert_eq!(bound(5.0, -1.0, 1.0), 1.0);
    assert_eq!(bound(-5.0, -1.0, 1.0), -1.0);
    assert!(bound(f64::NAN, -1.0, 1.0).is_nan());

    let mut env = Acrobot::new(AcrobotParams::default()).unwrap();
    env.set_state([0.0, 0.0, 100.0, -100.0]);
    env.step(Action::Zero);
    let [t1, t2, w1, w2] = env.state();
    assert_eq!((w1.abs(), w2.abs()), (4.0 * PI, 9.0 * PI), "both clipped");
    assert!((-PI..=PI).contains(&t1) && (-PI..=PI).contains(&t2));
}

#[test]
fn terminates_above_the_line() {
    let mut env = Acrobot::new(AcrobotParams::default()).unwrap();
    // Both links straight up: −cos π − cos π = 2 > 1.
    env.set_state([PI, 0.0, 0.0, 0.0]);
    let s = env.step(Action::Zero);
    assert!(s.terminated);
    assert_eq!(s.reward, 0.0);
    env.set_state([PI / 2.0, -PI / 2.0, 0.0, 0.0]);
    let s = env.step(Action::Zero);
    assert!(
        !s.terminated,
        "first link level, second hanging: the end is below the line"
    );
}

#[test]
fn truncates_at_max_steps() {
    let p = AcrobotParams {
        max_steps: 5,
        ..Default::default()
    };
    let mut env = Acrobot::new(p).unwrap();
    env.reset(&mut ChaCha8Rng::seed_from_u64(0));
    let flags: Vec<bool> = (0..6).map(|_| env.step(Action::Zero).truncated).collect();
    assert_eq!(flags, [false, false, false, false, true, true]);
}

#[test]
fn reset_is_float32_in_the_intervals() {
    let mut env = Acrobot::new(AcrobotParams::default()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for _ in 0..500 {
        env.reset(&mut rng);
        for v in env.state() {
            assert_eq!(v, f64::from(v as f32));
            assert!(v.abs() <= 0.1 + 1e-8);
        }
    }
    let a = env.reset(&mut ChaCha8Rng::seed_from_u64(9));
    let b = env.reset(&mut ChaCha8Rng::seed_from_u64(9));
    assert_eq!(a, b);
}
