"""Draw docs/maps.png: one test episode of each map scenario, run by `mpc-plan` for 8 s, with the robot's scan.

    python docs/maps_figure.py [--out docs/maps.png] [--seconds 8]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def frame(name: str, seconds: float) -> np.ndarray:
    import crowdzoo
    from crowdzoo.viz.frames import render_frame

    env = crowdzoo.parallel_env(dataset=name, human_policy="orca", split="test")
    env.reset(seed=0, options={"episode": 0})
    policy = crowdzoo.make_policy("mpc-plan")
    policy.reset()
    for _ in range(int(round(seconds / env.config.world.dt))):
        obs = env.observe("robot_0")
        _, _, term, trunc, _ = env.step({"robot_0": policy.act(obs[None])[0]})
        if term.get("robot_0") or trunc.get("robot_0") or "robot_0" not in env.agents:
            break
    return render_frame(env.frame_data(), size=(480, 480), show_scan=True)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "maps.png")
    ap.add_argument("--seconds", type=float, default=8.0)
    args = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = ("corridor", "doorway", "junction", "room")
    fig, axes = plt.subplots(1, 4, figsize=(16, 4.3))
    for ax, name in zip(axes, names):
        ax.imshow(frame(name, args.seconds))
        ax.set_title(f"{name} (test episode 0, mpc-plan)", fontsize=11)
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(args.out, dpi=80)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
