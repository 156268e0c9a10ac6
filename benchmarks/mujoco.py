"""Headless control steps per second of the MuJoCo backend (`crowdzoo.mujoco.sim.MujocoCrowdSim`).

Anchor: ≥ 1,000 control steps/s (≤ 1 ms per 0.1 s step) with 20 pedestrians on one core.

Each measurement runs `--steps` control steps (0.1 s each, 20 physics sub-steps of 5 ms) of a robot driving a
slowly varying (v, ω) among N pedestrians walking at 1 m/s in a 10 m × 10 m box around it (they bounce off its
walls and do pass through the robot now and then); the figure is the median over `--repeats` measurements. The
"physics only" column times the same number of bare ``mj_step`` sub-steps on the same model, the floor that
Python overhead sits on.

Usage::

    python benchmarks/mujoco.py [--steps 500] [--repeats 7] [--humans 20 60]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

# This file is named like the mujoco package: run as a script, its folder must not shadow `import mujoco`.
_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or os.getcwd()) != _HERE]
sys.path.insert(0, os.path.dirname(_HERE))

from crowdzoo.config import DEFAULT  # noqa: E402
from crowdzoo.mujoco.sim import MujocoCrowdSim  # noqa: E402

GOAL_STEPS_PER_S = 1000.0
GOAL_HUMANS = 20


def _episode_inputs(num_humans: int, steps: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pre-computed pedestrian positions (steps + 1, N, 2) and robot commands (steps, 2)."""
    rng = np.random.default_rng(seed)
    dt = DEFAULT.world.dt
    half = 5.0
    pos = rng.uniform(-half, half, (num_humans, 2))
    angle = rng.uniform(-np.pi, np.pi, num_humans)
    vel = np.stack([np.cos(angle), np.sin(angle)], axis=1)  # 1 m/s
    track = np.empty((steps + 1, num_humans, 2))
    track[0] = pos
    for k in range(steps):
        pos = pos + dt * vel
        out = np.abs(pos) > half
        vel[out] *= -1.0
        pos = np.clip(pos, -half, half)
        track[k + 1] = pos
    t = np.arange(steps) * dt
    commands = np.stack([0.5 + 0.4 * np.sin(0.3 * t), 1.5 * np.sin(0.7 * t)], axis=1)
    return track, np.ones(num_humans, dtype=bool), commands


def measure(num_humans: int, steps: int, repeats: int) -> dict[str, float]:
    sim = MujocoCrowdSim(num_humans)
    track, active, commands = _episode_inputs(num_humans, steps, seed=num_humans)
    rates, contacts = [], 0
    for rep in range(repeats + 1):  # the first run warms up
        sim.reset(np.zeros(3), track[0], active)
        t0 = time.perf_counter()
        for k in range(steps):
            r = sim.step(commands[k, 0], commands[k, 1], track[k + 1], active)
            contacts += r.collided
        elapsed = time.perf_counter() - t0
        if rep:
            rates.append(steps / elapsed)
    import mujoco

    physics = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        mujoco.mj_step(sim.model, sim.data, nstep=steps * sim.n_substeps)
        physics.append(steps / (time.perf_counter() - t0))
    return {
        "steps_per_s": float(np.median(rates)),
        "physics_only": float(np.median(physics)),
        "contact_steps": contacts / (repeats + 1),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=500, help="control steps per measurement")
    parser.add_argument("--repeats", type=int, default=7, help="measurements per crowd size (median taken)")
    parser.add_argument("--humans", type=int, nargs="+", default=[20, 60], help="crowd sizes")
    args = parser.parse_args(argv)

    print(f"MuJoCo backend, headless, one core; {args.steps} control steps × {args.repeats} (median), "
          f"dt = {DEFAULT.world.dt} s, 20 sub-steps of 5 ms")
    header = f"{'humans':>6} | {'steps/s':>9} | {'ms/step':>7} | {'physics only':>12} | {'goal':>12} | contact steps"
    print(header)
    print("-" * len(header))
    for n in args.humans:
        res = measure(n, args.steps, args.repeats)
        goal = f">= {GOAL_STEPS_PER_S:,.0f}" if n == GOAL_HUMANS else "-"
        verdict = ""
        if n == GOAL_HUMANS:
            verdict = "  (meets goal)" if res["steps_per_s"] >= GOAL_STEPS_PER_S else "  (BELOW goal)"
        print(
            f"{n:>6} | {res['steps_per_s']:>9,.0f} | {1e3 / res['steps_per_s']:>7.3f} | "
            f"{res['physics_only']:>12,.0f} | {goal:>12} | {res['contact_steps']:>6.0f} / {args.steps}{verdict}"
        )


if __name__ == "__main__":
    main()
