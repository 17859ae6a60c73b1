"""Benchmark of the writing module: environment throughput, sensing, estimation, PPO update.

Prints a table of medians over repeats on this machine's CPU (named in the header), with the
batched environment's throughput (transitions per CPU second) as a ratio against one scene
stepped alone in the same process. Wall and process CPU times are both shown: on a shared
machine the CPU time is the cleaner number. ``--cartpole`` adds the PPO cross-check on gymnasium's CartPole-v1 (CleanRL's settings,
150 k steps) and prints its learning curve.

``--backend both`` (default) times the NumPy and the Newton (SolverMuJoCo, MuJoCo C backend)
simulators in the same process; every throughput ratio is against the NumPy backend's one scene.

Usage: ``python benchmarks/bench_writing.py [--repeats 5] [--backend numpy|newton|both] [--cartpole]``
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time
from collections.abc import Callable

import numpy as np


def _cpu_name() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


_CPU: list[float] = []


def _median(fn: Callable[[], None], repeats: int) -> float:
    """Median wall time of ``fn`` over ``repeats`` calls; the median process CPU time goes to ``_CPU``."""
    times, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    _CPU.append(statistics.median(cpu))
    return statistics.median(times)


def main() -> None:
    """Run the benchmarks and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=5, help="env steps per repeat")
    ap.add_argument("--cartpole", action="store_true", help="also run the PPO CartPole-v1 cross-check")
    ap.add_argument("--backend", choices=("numpy", "newton", "both"), default="both")
    args = ap.parse_args()

    import torch

    from softact.rigid.writing.env import ACT_DIM, OBS_DIM, WritingEnvConfig, WritingVecEnv
    from softact.rigid.writing.ppo import Agent

    torch.set_num_threads(1)
    print(f"device: CPU {_cpu_name()} ({torch.get_num_threads()} torch thread); numpy {np.__version__}, torch {torch.__version__}")
    print("wall = median wall-clock seconds, cpu = median process CPU seconds (the machine is shared: cpu is the cleaner number)")
    print(f"{'case':44s} {'wall s':>9s} {'cpu s':>9s} {'cpu ms/transition':>18s} {'transitions/cpu s':>18s} {'ratio':>7s}")
    rng = np.random.default_rng(0)
    base_rate: float | None = None
    backends = ("numpy", "newton") if args.backend == "both" else (args.backend,)
    for backend in backends:
        for E in (1, 4, 12):
            env = WritingVecEnv(WritingEnvConfig(num_envs=E, backend=backend))
            env.reset(seed=0)

            def run(env: WritingVecEnv = env, E: int = E) -> None:
                for _ in range(args.steps):
                    env.step(np.zeros((E, ACT_DIM)))  # hold action: steady stepping, no resets

            t = _median(run, args.repeats)
            c = _CPU[-1]
            rate = E * args.steps / c
            base_rate = base_rate or rate
            n_phys = int(round(env.cfg.control_dt / env.cfg.physics_dt))
            label = f"{backend}: env step, {E} scene(s), {n_phys} x {env.cfg.physics_dt * 1000:g} ms"
            print(f"{label:44s} {t / args.steps:9.4f} {c / args.steps:9.4f} {1000 * c / (E * args.steps):18.2f} {rate:18.1f} {rate / base_rate:7.2f}")

        env = WritingVecEnv(WritingEnvConfig(num_envs=12, backend=backend))
        env.reset(seed=0)
        env.step(np.zeros((12, ACT_DIM)))
        for label, fn, n in (
            (f"{backend}: one physics step, 12 scenes", lambda: env.sim.advance(env.cfg.physics_dt), args.repeats * 4),
            (f"{backend}: tactile + estimator, 12 scenes", lambda: env._sense(None), args.repeats * 4),
        ):
            t = _median(fn, n)
            print(f"{label:44s} {t:9.5f} {_CPU[-1]:9.5f} {1000 * _CPU[-1] / 12:18.3f}")
        one = np.zeros(12, bool)
        one[0] = True
        t = _median(lambda: env.sim.reset(rng, one), args.repeats)
        print(f"{backend + ': reset + 0.5 s settle, 1 of 12 scenes':44s} {t:9.4f} {_CPU[-1]:9.4f}")

    agent = Agent(OBS_DIM, ACT_DIM, hidden=256)
    opt = torch.optim.Adam(agent.parameters(), lr=3e-4)
    obs = torch.randn(4200, OBS_DIM)
    act = torch.randn(4200, ACT_DIM)

    def update() -> None:
        for _ in range(2):
            for idx in torch.randperm(4200).split(1050):
                _, logp, _, v = agent.act(obs[idx], act[idx])
                loss = -(logp.mean()) + 0.5 * (v**2).mean()
                opt.zero_grad()
                loss.backward()
                opt.step()

    t = _median(update, args.repeats)
    print(f"{'PPO update: 4200 transitions, 2 epochs, 4 mb':44s} {t:9.4f} {_CPU[-1]:9.4f} {1000 * _CPU[-1] / 4200:18.4f}")

    if args.cartpole:
        from softact.rigid.writing.ppo import GymVecAdapter, PPOConfig, train

        cfg = PPOConfig(total_timesteps=150_000, num_envs=4, num_steps=128, update_epochs=4, num_minibatches=4, learning_rate=2.5e-4,
                        ent_coef=0.01, hidden=64, shared_trunk=False, seed=1)
        genv = GymVecAdapter("CartPole-v1", 4)
        t0 = time.perf_counter()
        res = train(genv, genv.observation_dim, genv.action_dim, cfg, None, discrete=True, progress=False)
        print(f"\nCartPole-v1 cross-check ({time.perf_counter() - t0:.0f} s): mean episodic return per 25 k steps")
        rows = [h for h in res.history if np.isfinite(h["episode_return"])]
        for k in range(0, 150_001, 25_000):
            near = [h["episode_return"] for h in rows if abs(h["global_step"] - k) <= 2_600]
            if near:
                print(f"  {k:7d} steps: {np.mean(near):7.1f}")


if __name__ == "__main__":
    main()
