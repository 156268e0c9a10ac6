"""``crowdzoo train METHOD --seeds 0,1,2 [--workers N]``: one run per seed, side by side on Ray tasks.

Each seed is an ordinary run of the trainer (its own folder ``<parent>/seed<S>/`` with policy.pt, curve and card);
the parent folder gets ``seeds.json`` with every seed's kept point and final point, and the spread of their
validation scores, so a recipe's seeds can be compared and the one with the best val score shipped. With
``--workers 1`` (the default) the seeds run one after the other in this process; Ray is optional
(``pip install "crowdzoo[ray]"``). A run is deterministic by its seed, so a seed trains the same weights on a
worker as in one process.
"""

from __future__ import annotations

import copy
import json
import time
from pathlib import Path

RAY_HINT = 'training seeds on several workers needs Ray: pip install "crowdzoo[ray]"'


def parse_seeds(text: str) -> list[int]:
    """"0,1,2" -> [0, 1, 2]; ValueError for anything but distinct non-negative integers."""
    try:
        seeds = [int(s) for s in str(text).split(",") if s.strip()]
    except ValueError:
        raise ValueError(f"--seeds takes comma-separated non-negative integers, got {text!r}") from None
    if not seeds or min(seeds) < 0 or len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds takes distinct non-negative integers, got {text!r}")
    return seeds


def train_one(method: str, args) -> dict:
    """One run of `method` on command-line arguments `args`; returns its summary (train.json's content)."""
    import torch

    torch.set_num_threads(1)
    if method == "hicrowd":
        from crowdzoo.train.hicrowd import options_from_args, train

        return train(options_from_args(args))
    if method == "sarl":
        from crowdzoo.train.sarl import train

        return train(args)
    if method == "crowdattn":
        from crowdzoo.train.crowdattn import train

        return train(args)
    raise ValueError(f"unknown method {method!r}; valid methods are ['crowdattn', 'hicrowd', 'sarl']")


def train_seeds(method: str, args, seeds: list[int], *, workers: int = 1, address: str | None = None) -> dict:
    """Train `method` once per seed (Ray tasks when `workers` > 1 or `address`), write ``seeds.json`` beside the
    runs and return its content."""
    if int(workers) < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    parent = Path(args.out) if getattr(args, "out", None) else (
        Path("runs") / method / f"{args.dataset}_{args.setting}_{time.strftime('%Y%m%d-%H%M%S')}_seeds")
    runs = []
    for s in seeds:
        a = copy.copy(args)
        a.seed, a.out, a.quiet = s, str((parent / f"seed{s}").resolve()), True
        runs.append(a)
    if int(workers) > 1 or address:
        from crowdzoo.eval.distributed import ray_cluster

        with ray_cluster(workers, address, hint=RAY_HINT) as ray:
            task = ray.remote(num_cpus=1)(train_one)
            summaries = ray.get([task.remote(method, a) for a in runs])
    else:
        summaries = [train_one(method, a) for a in runs]
    rows = [{"seed": s, "run": m["run"], "selected": m["selected"], "final": m["final"],
             "warning": m.get("warning")} for s, m in zip(seeds, summaries)]
    sr = [r["selected"]["SR"] for r in rows]
    def rank(r):  # the selection rule across seeds: val SR, then lower NT
        nt = r["selected"].get("NT")
        return r["selected"]["SR"], -(nt if nt is not None and nt == nt else float("inf"))

    best = max(rows, key=rank)
    out = {"method": method, "dataset": args.dataset, "setting": args.setting, "seeds": rows,
           "val_SR": {"min": min(sr), "max": max(sr), "mean": sum(sr) / len(sr)}, "best_seed": best["seed"]}
    parent.mkdir(parents=True, exist_ok=True)
    (parent / "seeds.json").write_text(json.dumps(out, indent=1, default=str, allow_nan=True))
    out["path"] = str(parent / "seeds.json")
    return out


def report(out: dict) -> None:
    """What ``crowdzoo train --seeds`` prints: each seed's kept point, the spread, the best seed on val."""
    print("| seed | kept at | val SR | val NT | run |\n|---:|---:|---:|---:|---|")
    for r in out["seeds"]:
        sel = r["selected"]
        print(f"| {r['seed']} | {sel['transitions']:,} | {sel['SR']:.3f} | {sel.get('NT', float('nan')):.2f} | "
              f"{r['run']} |")
    v = out["val_SR"]
    print(f"val SR over {len(out['seeds'])} seeds: mean {v['mean']:.3f}, min {v['min']:.3f}, max {v['max']:.3f}; "
          f"best on val: seed {out['best_seed']}; wrote {out['path']}")
