"""Regenerate the README's pictures (needs ETH-UCY for the replay picture: CROWDZOO_DATA).

    python docs/make_pictures.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import crowdzoo
from crowdzoo.policies.base import make_policy
from crowdzoo.viz.figures import frame_grid

HERE = Path(__file__).parent


def frames(dataset: str, human_policy: str, episode: int, policy: str, every: int, count: int):
    env = crowdzoo.parallel_env(dataset=dataset, human_policy=human_policy, split="test", render_mode="rgb_array")
    pol = make_policy(policy)
    obs, _ = env.reset(options={"episode": episode})
    pol.reset(np.arange(1))
    out, t = [env.render()], 0
    while env.agents and len(out) < count:
        obs, *_ = env.step({"robot_0": pol.act(obs["robot_0"][None])[0]})
        t += 1
        if t % every == 0:
            out.append(env.render())
    return out


def main() -> None:
    frame_grid(frames("synthetic", "orca", 3, "orca", 15, 4), HERE / "synthetic_online_orca.png", ncols=4)
    frame_grid(frames("eth_ucy", "replay", 120, "mpc", 20, 4), HERE / "eth_ucy_hotel_replay.png", ncols=4)


if __name__ == "__main__":
    main()
