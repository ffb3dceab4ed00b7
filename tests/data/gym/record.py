"""Record Gymnasium trajectories for metarl's Pendulum, Acrobot and MountainCarContinuous.

Not run by the tests: the tests replay the JSON files this writes (no Python at test time).

    python3 -m venv /tmp/gym && /tmp/gym/bin/pip install gymnasium==1.4.0 numpy==2.4.6
    /tmp/gym/bin/python tests/data/gym/record.py

writes tests/data/gym/{pendulum,acrobot,mountain_car_continuous}.json. Recorded with gymnasium
1.4.0, numpy 2.4.6, CPython 3.11.7, glibc 2.36 (x86-64); the versions are written into each file.

Each case sets the environment's attributes (named as metarl's parameters, lower case), an
internal start state (`env.unwrapped.state`) and a list of actions, then records after every
step the internal state, the observation, the reward and the two flags. The time limit is
Gymnasium's own `TimeLimit` wrapper with `max_episode_steps = max_steps`.

Floats: every number is written with Python's repr, which round-trips exactly; float32 values
(observations, MountainCar's state) are converted to float64 first, which is exact. Continuous
actions are stored as the float64 values drawn and handed to Gymnasium as
`np.array([a], dtype=np.float32)`, its action space's dtype, so the replay also checks the
float64 -> float32 rounding. A MountainCar case says which dtype its start state has:
`float64` is what `reset` leaves (Gymnasium computes that first step in float64), `float32`
is what every step leaves.
"""
import json
import math
import platform
import sys
from pathlib import Path

import gymnasium
import numpy as np
from gymnasium.envs.classic_control.acrobot import AcrobotEnv
from gymnasium.envs.classic_control.continuous_mountain_car import Continuous_MountainCarEnv
from gymnasium.envs.classic_control.pendulum import PendulumEnv
from gymnasium.wrappers import TimeLimit

OUT = Path(__file__).resolve().parent
STEPS = 60
VERSIONS = {
    "gymnasium": gymnasium.__version__,
    "numpy": np.__version__,
    "python": platform.python_version(),
    "libc": " ".join(platform.libc_ver()),
    "machine": platform.machine(),
}


def floats(xs):
    return [float(x) for x in xs]


def write(name, env_id, cases):
    for c in cases:
        json.dumps(c, allow_nan=False)  # every number finite, or stop here
    head = json.dumps({"env": env_id, "recorded_with": VERSIONS})[:-1]
    body = ",\n".join(json.dumps(c) for c in cases)
    (OUT / name).write_text(f'{head}, "cases": [\n{body}\n]}}\n')
    print(f"{name}: {len(cases)} cases, {sum(len(c['steps']) for c in cases)} steps", file=sys.stderr)


def run(env, start, actions, to_action):
    """Step `env` (a TimeLimit) from `start` through `actions`; one record per step."""
    env.reset(seed=0)  # starts the TimeLimit's step count; the state is replaced next
    env.unwrapped.state = start
    steps = []
    for a in actions:
        obs, reward, terminated, truncated, _ = env.step(to_action(a))
        steps.append({
            "state": floats(env.unwrapped.state),
            "obs": floats(obs),
            "reward": float(reward),
            "terminated": bool(terminated),
            "truncated": bool(truncated),
        })
    return steps


def continuous_actions(rng, bound, n):
    """Mostly inside [-bound, bound], some beyond it (clipped), some exactly at it or 0."""
    out = []
    for _ in range(n):
        r = rng.random()
        if r < 0.1:
            out.append(float(rng.choice([-bound, bound, 0.0])))
        elif r < 0.3:
            out.append(float(rng.uniform(-3 * bound, 3 * bound)))
        else:
            out.append(float(rng.uniform(-bound, bound)))
    return out


def pendulum(rng):
    settings = [
        {},
        {"m": 0.5, "l": 1.5},
        {"m": 1.7, "l": 0.3},
        {"g": 9.81},
        {"g": 3.7, "dt": 0.02},
        {"max_speed": 5.0},
        {"max_torque": 1.3},
        {"m": 0.8, "l": 1.25, "dt": 0.1},
        {"m": 0.2, "l": 1.8, "max_speed": 8.5, "max_torque": 0.7},
        {"m": 1.3, "l": 0.55, "g": 11.3, "dt": 0.033, "max_torque": 2.5, "max_speed": 6.5},
    ]
    cases = []
    for i, setting in enumerate(settings):
        for start_kind in ["uniform", "hanging", "wild"]:
            raw = PendulumEnv()
            for k, v in setting.items():
                setattr(raw, k, float(v))
            max_steps = 50 if start_kind == "hanging" else 200
            env = TimeLimit(raw, max_episode_steps=max_steps)
            if start_kind == "uniform":  # Gymnasium's reset distribution
                start = [rng.uniform(-math.pi, math.pi), rng.uniform(-1, 1)]
            elif start_kind == "hanging":  # CaDM's
                start = [rng.uniform(7 * math.pi / 8, 9 * math.pi / 8), rng.uniform(-0.2, 0.2)]
            else:  # angles far outside [-pi, pi], speeds beyond max_speed
                s = raw.max_speed + 2
                start = [rng.uniform(-12, 12), rng.uniform(-s, s)]
            actions = continuous_actions(rng, raw.max_torque, STEPS)
            params = {k: float(getattr(raw, k)) for k in ["g", "m", "l", "dt", "max_speed", "max_torque"]}
            params["max_steps"] = max_steps
            steps = run(env, np.array(start), actions, lambda a: np.array([a], dtype=np.float32))
            cases.append({"name": f"{i}-{start_kind}", "params": params, "start": floats(start),
                          "actions": actions, "steps": steps})
    write("pendulum.json", "Pendulum-v1", cases)


ACROBOT = {
    "link_length_1": "LINK_LENGTH_1",
    "link_length_2": "LINK_LENGTH_2",
    "link_mass_1": "LINK_MASS_1",
    "link_mass_2": "LINK_MASS_2",
    "link_com_pos_1": "LINK_COM_POS_1",
    "link_com_pos_2": "LINK_COM_POS_2",
    "link_moi": "LINK_MOI",
    "max_vel_1": "MAX_VEL_1",
    "max_vel_2": "MAX_VEL_2",
    "dt": "dt",
}


def acrobot(rng):
    settings = [
        {},
        {"link_mass_1": 0.5, "link_mass_2": 1.5},
        {"link_length_1": 1.4, "link_length_2": 0.6},
        {"link_com_pos_1": 0.3, "link_com_pos_2": 0.7},
        {"link_moi": 0.4},
        {"dt": 0.05},
        {"max_vel_1": 2.0, "max_vel_2": 5.0},
        {"link_length_2": 2.0},  # drawn only: the trajectories are the default's
        {"link_mass_1": 2.0, "link_mass_2": 0.7, "link_length_1": 0.8,
         "link_com_pos_1": 0.45, "link_com_pos_2": 0.55, "link_moi": 1.3},
        {"dt": 0.3, "link_mass_2": 0.3},
    ]
    cases = []
    for i, setting in enumerate(settings):
        for start_kind in ["reset", "wild", "swung"]:
            raw = AcrobotEnv()
            for k, v in setting.items():
                setattr(raw, ACROBOT[k], float(v))
            max_steps = 40 if start_kind == "reset" else 500
            env = TimeLimit(raw, max_episode_steps=max_steps)
            if start_kind == "reset":  # Gymnasium's: U[-0.1, 0.1], kept as float32
                start = rng.uniform(-0.1, 0.1, size=4).astype(np.float32)
            elif start_kind == "wild":  # any angles, speeds beyond the clips
                v1, v2 = 1.2 * raw.MAX_VEL_1, 1.2 * raw.MAX_VEL_2
                start = np.array([rng.uniform(-math.pi, math.pi), rng.uniform(-math.pi, math.pi),
                                  rng.uniform(-v1, v1), rng.uniform(-v2, v2)])
            else:  # swinging high: terminates within a few steps
                start = np.array([rng.uniform(2.0, 3.1), rng.uniform(-0.5, 0.5),
                                  rng.uniform(-2, 2), rng.uniform(-3, 3)])
            actions = [int(a) for a in rng.integers(0, 3, STEPS)]
            params = {k: float(getattr(raw, a)) for k, a in ACROBOT.items()}
            params["max_steps"] = max_steps
            steps = run(env, start, actions, lambda a: a)
            cases.append({"name": f"{i}-{start_kind}", "params": params, "start": floats(start),
                          "actions": actions, "steps": steps})
    write("acrobot.json", "Acrobot-v1", cases)


def mountain_car(rng):
    settings = [
        {},
        {"power": 0.003},
        {"power": 0.0008},
        {"max_speed": 0.03},
        {"goal_position": 0.3, "goal_velocity": 0.01},
        {"min_position": -1.0, "max_position": 0.5},
        {"power": 0.01, "max_speed": 0.1},
        {"goal_velocity": -0.02},
        {"power": 0.002, "min_position": -1.5, "goal_position": 0.5},
        {"max_speed": 0.05, "power": 0.0045},
    ]
    names = ["min_position", "max_position", "max_speed", "goal_position", "goal_velocity", "power"]
    cases = []
    for i, setting in enumerate(settings):
        for start_kind in ["reset", "random", "edge"]:
            raw = Continuous_MountainCarEnv()
            for k, v in setting.items():
                setattr(raw, k, float(v))
            max_steps = 45 if start_kind == "random" else 999
            env = TimeLimit(raw, max_episode_steps=max_steps)
            lo, hi, vmax = raw.min_position, raw.max_position, raw.max_speed
            if start_kind == "reset":  # Gymnasium's: a float64 array until the first step
                start, dtype = np.array([rng.uniform(-0.6, -0.4), 0]), "float64"
            elif start_kind == "random":
                start = np.array([rng.uniform(lo, hi), rng.uniform(-vmax, vmax)], dtype=np.float32)
                dtype = "float32"
            elif i % 2 == 0:  # against the left wall
                start = np.array([lo + rng.uniform(0, 0.05), -rng.uniform(0, vmax)], dtype=np.float32)
                dtype = "float32"
            else:  # just short of the goal, moving towards it
                start = np.array([raw.goal_position - rng.uniform(0, 0.1), rng.uniform(0, vmax)],
                                 dtype=np.float32)
                dtype = "float32"
            # Two cases in three rock the car (push along the velocity; back off for a while
            # once at the goal, so that the car leaves the right wall), one acts at random.
            rock = start_kind != "random"
            actions = []
            back_off = 0

            def to_action(a):
                return np.array([a], dtype=np.float32)

            env.reset(seed=0)
            env.unwrapped.state = start
            steps = []
            for t in range(STEPS):
                v = env.unwrapped.state[1]
                if rock and back_off > 0:
                    a, back_off = -float(rng.uniform(0.5, 1.6)), back_off - 1
                elif rock:
                    a = float(math.copysign(rng.uniform(0.5, 1.6), v if v != 0 else 1.0))
                else:
                    a = continuous_actions(rng, 1.0, 1)[0]
                actions.append(a)
                obs, reward, terminated, truncated, _ = env.step(to_action(a))
                if terminated and back_off == 0:
                    back_off = 8
                steps.append({
                    "state": floats(env.unwrapped.state),
                    "obs": floats(obs),
                    "reward": float(reward),
                    "terminated": bool(terminated),
                    "truncated": bool(truncated),
                })
            params = {k: float(getattr(raw, k)) for k in names}
            params["max_steps"] = max_steps
            cases.append({"name": f"{i}-{start_kind}", "params": params, "state_dtype": dtype,
                          "start": floats(start), "actions": actions, "steps": steps})
    write("mountain_car_continuous.json", "MountainCarContinuous-v0", cases)


if __name__ == "__main__":
    pendulum(np.random.default_rng(1))
    acrobot(np.random.default_rng(2))
    mountain_car(np.random.default_rng(3))
