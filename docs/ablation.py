"""The λ_f ablation of HiCrowd (the paper's Fig.: the follow reward speeds up learning), from training runs.

Reproduce (SAC, synthetic online, one run per λ_f, held-out train episodes for the curve):

    for lf in 0 1 5; do
      crowdzoo train hicrowd --algo sac --dataset synthetic --setting online --lambda-f $lf \\
          --transitions 30000 --seed 0 --out runs/ablation/lf$lf
    done
    python docs/ablation.py            # -> docs/ablation_lambda_f.png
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
