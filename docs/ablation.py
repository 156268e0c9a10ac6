"""The λ_f ablation of HiCrowd (the paper's Fig.: the follow reward speeds up learning), from training runs.

Reproduce (SAC, synthetic online, seed 0; each curve point runs the 50 evenly spaced validation episodes that
``crowdzoo train`` picks from the val split). λ_f = 1 ran 100k transitions (curve points every 10k); λ_f = 0 and
5 ran 20k transitions each (points every 2k):

    crowdzoo train hicrowd --algo sac --dataset synthetic --setting online --lambda-f 1 \
        --transitions 100000 --seed 0 --out runs/ablation/lf1
    for lf in 0 5; do
      crowdzoo train hicrowd --algo sac --dataset synthetic --setting online --lambda-f $lf \
          --transitions 20000 --seed 0 --out runs/ablation/lf$lf
    done
    python docs/ablation.py            # -> docs/ablation_lambda_f.png

The figure is the validation success rate (SR) against transitions with its 95 % Wilson interval
(`crowdzoo.eval.stats.wilson`) as a band. The curves hold the eval loop's metrics (SR, CR, TR, NT, PL, MP, FF),
not training returns, which would not compare across λ_f anyway (each run's λ_f weighs its follow term).

The PPO ablation (synthetic online, over the nearest-pedestrian MPC, 100k transitions for every λ_f, seeds 0
1 and 2; curve points every 10k), about 4 minutes per run::

    for lf in 0 1 5; do for seed in 0 1 2; do
      crowdzoo train hicrowd --algo ppo --dataset synthetic --setting online --cost nearest \
          --lambda-f $lf --transitions 100000 --seed $seed --out runs/ablation_ppo/lf${lf}_s${seed}
    done; done
    python docs/ablation.py runs/ablation_ppo    # -> docs/ablation_lambda_f_ppo.png

Several seeds of one λ_f are pooled point by point: SR is their successes over their episodes, and the interval
is Wilson's for that pooled count (it covers the episodes' sampling, not the spread between seeds). Runs written
before the val split (curve.json with ``success_rate``) are refused: train them again.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from crowdzoo.eval.stats import wilson

HERE = Path(__file__).parent


def _read(path: Path) -> dict:
    curve = json.loads(path.read_text())
    if "SR" not in curve or "points" not in curve:
        sys.exit(f"{path} is not a curve of the trainer scaffold (no 'SR'; written before the val split?); "
                 "train the run again, see this script's docstring")
    return curve


def pooled(group: list[dict]) -> dict:
    """One λ_f's curve from the runs (curve.json dicts) of its seeds, over the points they all have:
    transitions, SR (successes / episodes, pooled over the seeds) and its Wilson interval (lo, hi)."""
    n = min(len(d["points"]) for d in group)
    out = {"transitions": [p["transitions"] for p in group[0]["points"][:n]], "SR": [], "lo": [], "hi": []}
    for i in range(n):
        k = sum(round(d["points"][i]["SR"] * d["points"][i]["episodes"]) for d in group)
        m = sum(d["points"][i]["episodes"] for d in group)
        lo, hi = wilson(k, m)
        out["SR"].append(k / m)
        out["lo"].append(lo)
        out["hi"].append(hi)
    return out


def figure(curves: dict[str, dict], path: Path, title: str) -> Path:
    """SR against transitions, one line per λ_f, its Wilson interval shaded."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.0, 3.8), dpi=150, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    for label, c in curves.items():
        (line,) = ax.plot(c["transitions"], c["SR"], lw=1.6, marker="o", ms=3, label=label)
        ax.fill_between(c["transitions"], c["lo"], c["hi"], color=line.get_color(), alpha=0.2, lw=0)
    ax.set_xlabel("transitions")
    ax.set_ylabel("validation success rate (95 % Wilson)")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(True, lw=0.4, alpha=0.5)
    ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 3))
    ax.legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=fig.dpi, facecolor="white")
    return path


def main(run_dir: str = "runs/ablation") -> None:
    runs: dict[str, list[dict]] = {}
    for f in sorted(Path(run_dir).glob("lf*/curve.json")):
        lf = f.parent.name[2:].split("_s")[0]  # lf1 or lf1_s0
        runs.setdefault(lf, []).append(_read(f))
    if not runs:
        sys.exit(f"no runs under {run_dir}/lf*/curve.json; see this script's docstring")
    curves = {}
    for lf in sorted(runs, key=float):
        group = runs[lf]
        seeds = f" (pooled over {len(group)} seeds)" if len(group) > 1 else ""
        curves[f"λ_f = {lf}{seeds}"] = pooled(group)
    ppo = Path(run_dir).name.endswith("ppo")
    name = "ablation_lambda_f_ppo.png" if ppo else "ablation_lambda_f.png"
    title = ("HiCrowd (PPO, nearest-pedestrian MPC), synthetic online: follow-reward weight λ_f" if ppo
             else "HiCrowd (SAC), synthetic online: follow-reward weight λ_f")
    out = figure(curves, HERE / name, title)
    print(f"wrote {out}")
    for label, c in curves.items():
        print(label, "SR", [round(x, 2) for x in c["SR"]])


if __name__ == "__main__":
    main(*sys.argv[1:])
