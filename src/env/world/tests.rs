use super::*;
use rand::SeedableRng;

/// A world steps exactly as the simulator it wraps.
#[test]
fn worlds_step_as_their_simulators() {
    let p = PendulumParams {
        m: 0.7,
        ..PendulumParams::default()
    };
    let mut w = World::new(EnvParams::Pendulum(p)).unwrap();
    let mut e = Pendulum::new(p).unwrap();
    let mut r1 = crate::rng::Rng::seed_from_u64(3);
    let mut r2 = crate::rng::Rng::seed_from_u64(3);
    let o = w.reset(&mut r1);
    assert_eq!(&o[..3], &e.reset(&mut r2)[..]);
    assert_eq!(o[3], 0.0);
    for u in [0.5, -3.0, 1.25] {
        let (a, b) = (w.step(Act::scalar(u)), e.step(u));
        assert_eq!(&a.obs[..3], &b.obs[..]);
        assert_eq!(a.reward, b.reward);
    }
    let cp = CartPoleParams::default();
    let mut w = World::new(cp.into()).unwrap();
    let mut e = CartPole::new(cp).unwrap();
    assert_eq!(w.reset(&mut r1)[..4], e.reset(&mut r2));
    assert_eq!(w.step(Act::Discrete(1)).obs[..4], e.step(Action::Right).obs);
    let ap = AcrobotParams {
        link_mass_2: 1.7,
        ..AcrobotParams::default()
    };
    let mut w = World::new(EnvParams::Acrobot(ap)).unwrap();
    let mut e = Acrobot::new(ap).unwrap();
    assert_eq!(w.reset(&mut r1), e.reset(&mut r2));
    for i in [0, 2, 1, 2, 2] {
        let (a, b) = (
            w.step(Act::Discrete(i)),
            e.step(acrobot::Action::from_index(i).unwrap()),
        );
        assert_eq!(a.obs, b.obs);
        assert_eq!(
            (a.reward, a.terminated, a.truncated),
            (b.reward, b.terminated, b.truncated)
        );
    }
    assert_eq!(w.params().action_space(), ActionSpace::Discrete(3));
    let mp = MountainCarParams {
        power: 0.004,
        ..MountainCarParams::default()
    };
    let mut w = World::new(EnvParams::MountainCar(mp)).unwrap();
    let mut e = MountainCar::new(mp).unwrap();
    let o = w.reset(&mut r1);
    assert_eq!(&o[..2], &e.reset(&mut r2)[..]);
    assert_eq!(o[2..], [0.0; MAX_OBS - 2]);
    for u in [1.0, 0.3, -2.5, 1.0] {
        let (a, b) = (w.step(Act::scalar(u)), e.step(u));
        assert_eq!(&a.obs[..2], &b.obs[..]);
        assert_eq!(
            (a.reward, a.terminated, a.truncated),
            (b.reward, b.terminated, b.truncated)
        );
    }
    assert_eq!(
        w.params().action_space(),
        ActionSpace::Continuous { high: 1.0, dim: 1 }
    );
    assert_eq!(w.kind(), EnvKind::MountainCarContinuous);
    // Acrobot's action as a number is its torque.
    let torques = [0, 1, 2].map(|i| Act::Discrete(i).value(EnvKind::Acrobot));
    assert_eq!(torques, [-1.0, 0.0, 1.0]);
    assert_eq!(Act::Discrete(0).value(EnvKind::CartPole), -1.0);
}

/// Pendulum's random actions cover its torque range, and only it.
#[test]
fn random_torques_fill_the_bounds() {
    let p = PendulumParams {
        max_torque: 0.5,
        ..PendulumParams::default()
    };
    let space = EnvParams::Pendulum(p).action_space();
    let mut rng = crate::rng::Rng::seed_from_u64(0);
    let us: Vec<f64> = (0..2000)
        .map(|_| space.sample(&mut rng).value(EnvKind::Pendulum))
        .collect();
    assert!(us.iter().all(|u| u.abs() <= 0.5));
    assert!(us.iter().any(|&u| u > 0.45) && us.iter().any(|&u| u < -0.45));
}

/// The point robot through the world: two action numbers reach the robot in order, its
/// random actions are two independent numbers within `±max_action`, and a one-number
/// space still draws one number per action (Pendulum's stream unchanged).
#[test]
fn the_point_robot_takes_two_numbers() {
    let p = PointRobotParams {
        reward: point_robot::Reward::Dense,
        goal_angle: 1.0,
        ..PointRobotParams::default()
    };
    let mut w = World::new(EnvParams::PointRobot(p)).unwrap();
    let mut e = PointRobot::new(p).unwrap();
    let mut rng = crate::rng::Rng::seed_from_u64(1);
    assert_eq!(w.reset(&mut rng), [0.0; MAX_OBS]);
    e.reset();
    for u in [[0.05, -0.02], [0.3, 0.01], [-0.07, 0.09]] {
        let (a, b) = (w.step(Act::Continuous(u)), e.step(u));
        assert_eq!(&a.obs[..2], &b.obs[..]);
        assert_eq!((a.reward, a.truncated), (b.reward, b.truncated));
    }
    assert!((w.step(Act::Continuous([0.0, 0.0])).obs[0] - 0.08).abs() < 1e-15);
    assert_eq!(
        (
            EnvKind::PointRobot.action_dim(),
            EnvKind::Pendulum.action_dim()
        ),
        (2, 1)
    );
    let space = w.params().action_space();
    assert_eq!(space, ActionSpace::Continuous { high: 0.1, dim: 2 });
    let draws: Vec<[f64; MAX_ACT]> = (0..500)
        .map(|_| match space.sample(&mut rng) {
            Act::Continuous(u) => u,
            a => panic!("{a:?}"),
        })
        .collect();
    assert!(draws.iter().flatten().all(|u| u.abs() <= 0.1));
    let var = 0.1f64.powi(2) / 3.0; // of U[−0.1, 0.1]
    for j in 0..2 {
        let v = draws.iter().map(|u| u[j] * u[j]).sum::<f64>() / 500.0;
        assert!(
            (v / var - 1.0).abs() < 0.2,
            "dimension {j} is uniform on the box: {v}"
        );
    }
    let corr: f64 = draws.iter().map(|u| u[0] * u[1]).sum::<f64>() / 500.0 / var;
    assert!(corr.abs() < 0.2, "the two numbers are independent: {corr}");
    let mut values = [9.0; 2];
    Act::Continuous([0.25, -0.5]).write_values(EnvKind::PointRobot, &mut values);
    assert_eq!(values, [0.25, -0.5]);
    // A one-number space draws one number: the second stays 0 and the stream moves by one.
    let one = ActionSpace::Continuous { high: 2.0, dim: 1 };
    let (mut r1, mut r2) = (
        crate::rng::Rng::seed_from_u64(4),
        crate::rng::Rng::seed_from_u64(4),
    );
    let a = one.sample(&mut r1);
    assert_eq!(a, Act::scalar(r2.random_range(-2.0..=2.0)));
    assert_eq!(r1.random::<u64>(), r2.random::<u64>());
}

/// `index_of` inverts `value` for every action of every discrete kind.
#[test]
fn action_values_map_back_to_their_indices() {
    for (kind, n) in [
        (EnvKind::CartPole, 2),
        (EnvKind::Acrobot, 3),
        (EnvKind::GridNavi, 5),
    ] {
        assert_eq!(kind.action_outputs(), n);
        for i in 0..n {
            let v = Act::Discrete(i).value(kind);
            assert_eq!(Act::index_of(kind, v), i, "{} action {i}", kind.name());
        }
    }
}

#[test]
fn param_refs_read_and_write_their_kind() {
    let m = EnvKind::Pendulum.param("m").unwrap();
    let mut p = EnvParams::default_of(EnvKind::Pendulum);
    m.set(&mut p, 0.3);
    assert_eq!(m.get(&p), 0.3);
    assert_eq!(m.name(), "m");
    assert!(EnvKind::Pendulum.param("masspole").is_none());
    let mp = EnvKind::CartPole.param("masspole").unwrap();
    assert_eq!(mp.get(&EnvParams::default()), 0.1);
}
