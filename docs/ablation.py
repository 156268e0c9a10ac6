"""The λ_f ablation of HiCrowd (the paper's Fig.: the follow reward speeds up learning), from training runs.

Reproduce (SAC, synthetic online, seed 0, 50 held-out train episodes for the curve). λ_f = 1 is the shipped
checkpoint's 100k run (curve points every 10k); λ_f = 0 and 5 ran 20k transitions each (points every 2k):

    crowdzoo train hicrowd --algo sac --dataset synthetic --setting online --lambda-f 1 \
        --transitions 100000 --seed 0 --out runs/ablation/lf1
    for lf in 0 5; do
      crowdzoo train hicrowd --algo sac --dataset synthetic --setting online --lambda-f $lf \
          --transitions 20000 --seed 0 --out runs/ablation/lf$lf
    done
    python docs/ablation.py            # -> docs/ablation_lambda_f.png

The returns are each run's own (its λ_f weighs the follow term), so only the success rates compare directly.

The PPO ablation (synthetic online, over the nearest-pedestrian MPC, 100k transitions for every λ_f, seeds 0
1 and 2; curve points every 10k, averaged over the seeds), about 4 minutes per run::

    for lf in 0 1 5; do for seed in 0 1 2; do
      crowdzoo train hicrowd --algo ppo --dataset synthetic --setting online --mpc-safety nearest \
          --lambda-f $lf --transitions 100000 --seed $seed --out runs/ablation_ppo/lf${lf}_s${seed}
    done; done
    python docs/ablation.py runs/ablation_ppo    # -> docs/ablation_lambda_f_ppo.png
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from crowdzoo.viz.figures import learning_curve_figure

HERE = Path(__file__).parent


def main(run_dir: str = "runs/ablation") -> None:
    runs: dict[str, list[dict]] = {}
    for f in sorted(Path(run_dir).glob("lf*/curve.json")):
        lf = f.parent.name[2:].split("_s")[0]  # lf1 or lf1_s0
        runs.setdefault(lf, []).append(json.loads(f.read_text()))
    if not runs:
        sys.exit(f"no runs under {run_dir}/lf*/curve.json; see this script's docstring")
    curves = {}
    for lf in sorted(runs, key=float):
        group = runs[lf]
        n = min(len(d["transitions"]) for d in group)
        mean = {k: [sum(d[k][i] for d in group) / len(group) for i in range(n)] for k in ("success_rate", "return")}
        seeds = f" (mean of {len(group)} seeds)" if len(group) > 1 else ""
        curves[f"λ_f = {lf}{seeds}"] = {"transitions": group[0]["transitions"][:n], **mean}
    ppo = Path(run_dir).name.endswith("ppo")
    name = "ablation_lambda_f_ppo.png" if ppo else "ablation_lambda_f.png"
    title = ("HiCrowd (PPO, nearest-pedestrian MPC), synthetic online: follow-reward weight λ_f" if ppo
             else "HiCrowd (SAC), synthetic online: follow-reward weight λ_f")
    out = learning_curve_figure(curves, HERE / name, title=title)
    print(f"wrote {out}")
    for label, c in curves.items():
        print(label, "SR", [round(x, 2) for x in c["success_rate"]])


if __name__ == "__main__":
    main(*sys.argv[1:])
