"""Print the README's results tables from the JSON files `crowdzoo eval --json` wrote into docs/results/.

    python docs/tables.py
"""

from __future__ import annotations

import json
from pathlib import Path

from crowdzoo.eval.metrics import format_table

HERE = Path(__file__).parent / "results"
ORDER = ["hicrowd", "mpc", "crowdattn", "orca", "sarl", "straight", "hicrowd-ppo", "hicrowd-nearest",
         "hicrowd-ppo-nearest", "mpc-nearest", "hicrowd-anchor", "mpc-carrot",
         "hicrowd-margin", "mpc-margin", "hicrowd-lookahead", "hicrowd-lookahead-time", "mpc-lookahead",
         "hicrowd-plan", "hicrowd-plan-time", "mpc-plan"]
NAMES = {"hicrowd": "HiCrowd (crowdzoo)", "mpc": "MPC", "crowdattn": "CrowdAttn", "orca": "ORCA", "sarl": "SARL",
         "straight": "Straight (floor)", "hicrowd-nearest": "HiCrowd, nearest-pedestrian MPC",
         "mpc-nearest": "MPC, nearest pedestrian (public code's J_safe)", "hicrowd-ppo": "HiCrowd, PPO",
         "hicrowd-ppo-nearest": "HiCrowd, PPO, nearest-pedestrian MPC",
         "hicrowd-anchor": "HiCrowd, nearest-pedestrian MPC, carrot prior + anchor",
         "mpc-carrot": "MPC, nearest pedestrian, aimed 1 m ahead (carrot)",
         "hicrowd-margin": "HiCrowd, margin-cost MPC, carrot prior + anchor",
         "mpc-margin": "MPC, margin cost, aimed 1 m ahead (carrot)",
         "hicrowd-lookahead": "HiCrowd, margin cost + 2 s lookahead MPC, carrot prior + anchor",
         "hicrowd-lookahead-time": "HiCrowd, the same, time-disjoint held-out (`--heldout time`)",
         "mpc-lookahead": "MPC, margin cost + 2 s lookahead, aimed 1 m ahead (carrot)",
         "hicrowd-plan": "HiCrowd, margin cost + 2 s lookahead MPC, space-time plan prior + anchor",
         "hicrowd-plan-time": "HiCrowd, the plan-prior run with a time-disjoint held-out (`--heldout time`)",
         "mpc-plan": "MPC, margin cost + 2 s lookahead, aimed along a 3 s space-time plan"}
PAPER_HICROWD = {("eth_ucy", "online"): (1.00, 19.10, 0.001), ("synthetic", "online"): (1.00, 30.88, 0.000),
                 ("eth_ucy", "offline"): (0.88, 21.82, 0.001), ("synthetic", "offline"): (0.99, 35.21, 0.000)}
"""HiCrowd's own results in its paper (SR, NT, FF) on its episodes, for reference; the other columns are not given."""


def main() -> None:
    for ds in ("synthetic", "eth_ucy"):
        for st in ("online", "offline"):
            rows = {}
            n = None
            for p in ORDER:
                f = HERE / f"{p}_{ds}_{st}.json"
                if f.exists():
                    d = json.loads(f.read_text())
                    rows[NAMES[p]] = d["metrics"]
                    n = d["episodes"]
            if rows:
                sr, nt, ff = PAPER_HICROWD[(ds, st)]
                rows["HiCrowd (paper, its own episodes)"] = {"SR": sr, "NT": nt, "FF": ff}
                print(format_table(rows, f"{ds}, {st} ({n} test episodes)"))
                print()


if __name__ == "__main__":
    main()
