"""The fastest thing a researcher would pick instead of metarl for one CartPole: rejax's PPO
on gymnax's CartPole-v1 (jit + vmap over 10 seeds), beside `metarl train` of the same single,
context-free CartPole (REINFORCE) to solved. Not part of the test suite (it needs Python):

    # gymnax 1.x returns 6 values from step, which rejax 0.1.3 does not unpack.
    python3 -m venv /tmp/jaxenv && /tmp/jaxenv/bin/pip install jax rejax "gymnax==0.0.9"
    cargo build --release
    /tmp/jaxenv/bin/python benches/peers/rejax_cartpole.py [--metarl target/release/metarl]

rejax: 10 seeds x 65,536 env steps (rejax's PPO defaults otherwise: 64 envs, 64x64 swish
networks), timed after a separate compile; each seed's greedy policy is then evaluated on
100 episodes capped at 200 steps (CartPole-v0's horizon, metarl's `env.max_steps`), "solved"
when the mean return exceeds 195. metarl: `train --seeds 0..10 --threads 1` of one variant
(Gymnasium's default parameters) with `agent.context = "none"`, whole process, wall clock; a
seed is solved by the tool's own rule (greedy evaluation above 195 on every training
variant). Both on one core (`taskset -c 1` for the whole script is the fair setting: jax
otherwise uses every core for its compiler and runtime).
"""

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time

SEEDS = 10
STEPS = 65_536


def cpu_model():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def rejax_run():
    import jax
    import jax.numpy as jnp
    from rejax import PPO
    import gymnax

    algo = PPO.create(env="CartPole-v1", total_timesteps=STEPS, eval_freq=STEPS)
    keys = jax.random.split(jax.random.PRNGKey(0), SEEDS)
    train = jax.jit(jax.vmap(algo.train))
    t0 = time.perf_counter()
    compiled = train.lower(keys).compile()
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    states, _ = compiled(keys)
    jax.block_until_ready(states)
    train_s = time.perf_counter() - t0
    env, env_params = gymnax.make("CartPole-v1")

    def greedy_return(ts, key):
        def act(obs):
            if getattr(algo, "normalize_observations", False):
                obs = algo.normalize_obs(ts.obs_rms_state, obs)
            dist = algo.actor.apply(ts.actor_ts.params, obs[None], method="_action_dist")
            return dist.mode()[0]

        def step(carry):
            key, state, obs, done, ret, t = carry
            key, k = jax.random.split(key)
            obs, state, reward, d, _ = env.step(k, state, act(obs), env_params)
            return key, state, obs, done | d, ret + reward * (1 - done), t + 1

        key, k = jax.random.split(key)
        obs, state = env.reset(k, env_params)
        carry = (key, state, obs, False, 0.0, 0)
        carry = jax.lax.while_loop(lambda c: (c[5] < 200) & ~c[3], step, carry)
        return carry[4]

    episodes = jax.jit(jax.vmap(greedy_return, in_axes=(None, 0)))
    means = []
    for i in range(SEEDS):
        ts = jax.tree_util.tree_map(lambda x: x[i], states)
        returns = episodes(ts, jax.random.split(jax.random.PRNGKey(100 + i), 100))
        means.append(float(jnp.mean(returns)))
    return {
        "jax": jax.__version__,
        "compile_s": compile_s,
        "train_s": train_s,
        "mean_returns": means,
        "solved": sum(m > 195 for m in means),
    }


def metarl_run(binary):
    config = {
        "name": "single-cartpole",
        "env": {"max_steps": 200},
        "agent": {"context": "none"},
        "train_variants": [{"name": "default", "params": {}}],
        "unseen_variants": [],
        "eval": {"trials": 20, "threshold": 195.0},
    }
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "single.json")
        with open(path, "w") as f:
            json.dump(config, f)
        cmd = [binary, "train", "-q", "--config", path, "--seeds", "0..10", "--threads", "1",
               "--out", os.path.join(tmp, "run")]
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, cwd=tmp)
        wall = time.perf_counter() - t0
        solved = 0
        for seed in range(SEEDS):
            with open(os.path.join(tmp, "run", f"seed-{seed}", "model.json")) as f:
                solved += bool(json.load(f)["summary"]["solved"])
    return {"command": " ".join(cmd[:2] + ["--config", "single.json"] + cmd[5:9]),
            "wall_s": wall, "solved": solved}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--metarl", default="target/release/metarl")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    print(f"machine: {cpu_model()}, {os.cpu_count()} cores visible; "
          f"METARL_SIMD={os.environ.get('METARL_SIMD', '(unset)')}; python {sys.version.split()[0]}")
    rejax = [rejax_run() for _ in range(args.repeats)]
    binary = os.path.abspath(args.metarl)
    metarl = [metarl_run(binary) for _ in range(args.repeats)]
    for r in rejax:
        print(f"rejax PPO (jax {r['jax']}): compile {r['compile_s']:.1f} s, train {r['train_s']:.2f} s, "
              f"{r['solved']}/10 above 195 (means {', '.join(f'{m:.0f}' for m in r['mean_returns'])})")
    for m in metarl:
        print(f"metarl ({m['command']}): {m['wall_s']:.2f} s whole process, {m['solved']}/10 solved")
    best_rejax = min(r["train_s"] for r in rejax)
    worst_metarl = max(m["wall_s"] for m in metarl)
    print(f"rejax's fastest train-only time / metarl's slowest whole process: "
          f"{best_rejax / worst_metarl:.1f}x")


if __name__ == "__main__":
    main()
