"""Regenerate tests/data/gymnasium_cartpole.json from Gymnasium itself.

    pip install gymnasium==1.4.0 numpy
    python3 tests/data/gen_gymnasium_cartpole.py > tests/data/gymnasium_cartpole.json

Each case sets CartPole's parameters (recomputing the derived total mass and pole-mass*length,
which Gymnasium only computes in __init__), a start state and an action sequence, and records
Gymnasium's internal float64 state, reward and termination after every step.
"""
import json

import numpy as np
from gymnasium.envs.classic_control.cartpole import CartPoleEnv

rng = np.random.default_rng(12345)
cases = []
settings = [
    dict(),
    dict(masspole=0.05, length=0.4),
    dict(masspole=0.2, length=0.6),
    dict(masspole=3.0, length=3.0, masscart=0.5),
    dict(masspole=0.01, length=0.05),
    dict(masspole=1.0, length=1.5, masscart=2.0, gravity=3.7, force_mag=7.5, tau=0.01),
]
for integrator in ["euler", "semi-implicit-euler"]:
    for params in settings:
        for start in ["reset", "wild"]:
            env = CartPoleEnv()
            env.kinematics_integrator = "euler" if integrator == "euler" else "semi-implicit"
            for k, v in params.items():
                setattr(env, k, v)
            env.total_mass = env.masspole + env.masscart
            env.polemass_length = env.masspole * env.length
            if start == "reset":
                state = rng.uniform(-0.05, 0.05, size=4)
            else:
                state = rng.uniform([-1.0, -2.0, -0.15, -2.0], [1.0, 2.0, 0.15, 2.0])
            env.reset(seed=0)
            env.state = np.array(state, dtype=np.float64)
            actions = [int(a) for a in rng.integers(0, 2, size=60)]
            steps = []
            for a in actions:
                _, reward, terminated, _, _ = env.step(a)
                steps.append(dict(state=[float(v) for v in env.state], reward=float(reward),
                                  terminated=bool(terminated)))
            full = dict(gravity=env.gravity, masscart=env.masscart, masspole=env.masspole,
                        length=env.length, force_mag=env.force_mag, tau=env.tau)
            cases.append(dict(integrator=integrator, params=full, start=[float(v) for v in state],
                              actions=actions, steps=steps))

# Random parameter settings over wide ranges (log-uniform), both integrators.
for k in range(40):
    params = dict(
        masspole=float(np.exp(rng.uniform(np.log(0.001), np.log(10.0)))),
        length=float(np.exp(rng.uniform(np.log(0.01), np.log(10.0)))),
        masscart=float(np.exp(rng.uniform(np.log(0.05), np.log(20.0)))),
        gravity=float(rng.uniform(0.0, 25.0)),
        force_mag=float(np.exp(rng.uniform(np.log(0.1), np.log(50.0)))),
        tau=float(np.exp(rng.uniform(np.log(0.001), np.log(0.1)))),
    )
    integrator = "euler" if k % 2 == 0 else "semi-implicit-euler"
    env = CartPoleEnv()
    env.kinematics_integrator = "euler" if integrator == "euler" else "semi-implicit"
    for key, v in params.items():
        setattr(env, key, v)
    env.total_mass = env.masspole + env.masscart
    env.polemass_length = env.masspole * env.length
    env.reset(seed=0)
    state = rng.uniform([-1.0, -2.0, -0.2, -2.0], [1.0, 2.0, 0.2, 2.0])
    env.state = np.array(state, dtype=np.float64)
    actions = [int(a) for a in rng.integers(0, 2, size=30)]
    steps = []
    for a in actions:
        _, reward, terminated, _, _ = env.step(a)
        steps.append(dict(state=[float(v) for v in env.state], reward=float(reward),
                          terminated=bool(terminated)))
    cases.append(dict(integrator=integrator, params=params, start=[float(v) for v in state],
                      actions=actions, steps=steps))

print(json.dumps(dict(gymnasium="1.4.0", cases=cases)))
