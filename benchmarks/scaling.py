"""Env-steps per second against crowd size and batch size, crowdzoo and its peers, one figure.

    python benchmarks/scaling.py [--quick] [--out docs/speed_scaling.png]

Left: 1 robot + N ORCA pedestrians (N = 10 ... 1000), one env: crowdzoo `World.step` + `observe` and
`vector_env` (B = 1); navground's C++ `World.run`; navground-learning's Gymnasium env; ir-sim (pyrvo ORCA) up to
N = 200 (it runs at about 50 steps/s there). Right: 20 pedestrians, total env-steps/s over a batch of B = 1 ... 256
envs: crowdzoo `vector_env` and a Gymnasium SyncVectorEnv of navground-learning envs. At each point every series
runs once per round, rounds interleaved; the plot shows the median over rounds, and the numbers go to a JSON file
beside the PNG. The workload and what differs between the simulators: benchmarks/peers.py. Peers that are not
installed are left out of the plot and named in its legend's place in the printout.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import statistics
import sys

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import peers as P  # noqa: E402

CROWD = {  # name: (timer factory, largest N)
    "crowdzoo World.step + observe": (lambda n: P.crowdzoo_world(n, 1), 1000),
    "crowdzoo vector_env, B = 1": (lambda n: P.crowdzoo_vector(n, 1), 1000),
    "navground World.run (C++, no obs.)": (P.navground_world, 1000),
    "navground-learning Gymnasium env": (P.navground_gym, 1000),
    "ir-sim 2.12 (pyrvo ORCA, no obs.)": (P.irsim_env, 200),
}
BATCH = {
    "crowdzoo vector_env": lambda B: P.crowdzoo_vector(20, B),
    "navground-learning SyncVectorEnv": lambda B: P.navground_vector(20, B),
}


def measure(factories: dict, points: list[int], seconds: float, rounds: int, limit: dict | None = None) -> dict:
    out: dict[str, dict] = {k: {} for k in factories}
    for x in points:
        timers = {k: (f(x) if (limit is None or x <= limit[k]) else None) for k, f in factories.items()}
        rates = P.interleave(timers, seconds, rounds)
        for k, r in rates.items():
            out[k][x] = statistics.median(r)
        print(f"  {x:>5}: " + ", ".join(f"{k} {v:,.0f}" for k, v in ((k, out[k].get(x)) for k in out) if v),
              flush=True)
    return out


def plot(data: dict, path: str, title: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    styles = {"crowdzoo": dict(lw=2.2), "navground": dict(ls="--"), "ir-sim": dict(ls=":")}
    colours = {"crowdzoo World": "C0", "crowdzoo vector": "C1", "navground World": "C2", "navground-learning": "C3",
               "ir-sim": "C4"}
    for ax, key, xlabel in ((axes[0], "crowd", "pedestrians N (one env)"),
                            (axes[1], "batch", "batch size B (20 pedestrians each)")):
        for name, pts in data[key].items():
            if not pts:
                continue
            xs = sorted(int(x) for x in pts)
            st = dict(next((v for k, v in styles.items() if name.startswith(k)), {}))
            st["color"] = next((v for k, v in colours.items() if name.startswith(k)), None)
            ax.plot(xs, [pts[x] if x in pts else pts[str(x)] for x in xs], marker="o", ms=4, label=name, **st)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(xlabel)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("env-steps/s")
    axes[1].set_ylabel("env-steps/s, total over the batch")
    axes[0].set_title("crowd size, 1 robot + N ORCA pedestrians", fontsize=10)
    axes[1].set_title("batch size", fontsize=10)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def table(data: dict) -> str:
    """The figure's numbers as two markdown tables (env-steps/s), crowdzoo first, '–' where a series has no point."""
    lines = []
    for key, head in (("crowd", "pedestrians"), ("batch", "B")):
        series = data[key]
        xs = sorted({int(x) for pts in series.values() for x in pts})
        lines.append(f"| {head} | " + " | ".join(series) + " |")
        lines.append("|---:|" + "---:|" * len(series))
        for x in xs:
            cells = []
            for pts in series.values():
                v = pts.get(x, pts.get(str(x)))
                cells.append(f"{v:,.0f}" if v else "–")
            lines.append(f"| {x} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer points, one short round (about a minute)")
    ap.add_argument("--seconds", type=float, default=None)
    ap.add_argument("--rounds", type=int, default=None)
    ap.add_argument("--table", action="store_true", help="print the tables of the JSON beside --out, run nothing")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "..", "docs", "speed_scaling.png"))
    args = ap.parse_args()
    if args.table:
        with open(os.path.splitext(os.path.abspath(args.out))[0] + ".json") as f:
            print(table(json.load(f)))
        return
    seconds = args.seconds or (0.25 if args.quick else 0.6)
    rounds = args.rounds or (1 if args.quick else 3)
    crowd_pts = [10, 50, 200, 1000] if args.quick else [10, 20, 50, 100, 200, 500, 1000]
    batch_pts = [1, 8, 64, 256] if args.quick else [1, 4, 16, 64, 256]
    missing = [name for name, ok in (("navground", P._navground()), ("navground-learning", P._navground_learning()),
                                     ("ir-sim", P._irsim())) if ok is None]
    for m in missing:
        print(f"{m}: {P.NOT_INSTALLED}")
    cmd = "python benchmarks/scaling.py" + (" --quick" if args.quick else "")
    st = P.stamp()
    print(f"# {cmd}  ({st}; {seconds} s per series per round, {rounds} rounds, median)")
    print("crowd size:")
    crowd = measure({k: f for k, (f, _) in CROWD.items()}, crowd_pts, seconds, rounds,
                    limit={k: m for k, (_, m) in CROWD.items()})
    print("batch size:")
    batch = measure(BATCH, batch_pts, seconds, rounds)
    data = {"date": str(datetime.date.today()), "stamp": st, "command": cmd, "seconds": seconds, "rounds": rounds,
            "crowd": crowd, "batch": batch}
    out = os.path.abspath(args.out)
    with open(os.path.splitext(out)[0] + ".json", "w") as f:
        json.dump(data, f, indent=1)
    plot(data, out, f"{cmd}, {data['date']}, medians of {rounds} interleaved rounds, 2-core shared CPU, one core each")
    print(table(data))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
