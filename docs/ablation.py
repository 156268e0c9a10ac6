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
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from crowdzoo.viz.figures import learning_curve_figure

HERE = Path(__file__).parent


def main(run_dir: str = "runs/ablation") -> None:
    curves = {}
    for f in sorted(Path(run_dir).glob("lf*/curve.json")):
        d = json.loads(f.read_text())
        curves[f"λ_f = {f.parent.name[2:]}"] = {k: d[k] for k in ("transitions", "success_rate", "return")}
    if not curves:
        sys.exit(f"no runs under {run_dir}/lf*/curve.json; see this script's docstring")
    out = learning_curve_figure(curves, HERE / "ablation_lambda_f.png",
                                title="HiCrowd (SAC), synthetic online: follow-reward weight λ_f")
    print(f"wrote {out}")
    for name, c in curves.items():
        print(name, "SR", [round(x, 2) for x in c["success_rate"]])


if __name__ == "__main__":
    main(*sys.argv[1:])
