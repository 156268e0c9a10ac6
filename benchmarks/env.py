"""Robot env-steps per second with 20 and 60 ORCA pedestrians, single env and a batch of 64, and the same
workload in the pip-installable peers, side by side, in one run.

Anchors: CrowdNav (vita-epfl), measured on this machine's kind on another day: 162 steps/s with 20 humans, 3.4k
with 5 (a fixed figure, kept as a column). The peers are measured here, in the same run, when installed
(``pip install "crowdzoo[bench]"``): navground 0.7 (`navground`, its C++ `World.run`), navground-learning 0.2
(its Gymnasium and PettingZoo envs, and a Gymnasium SyncVectorEnv of them) and ir-sim 2.12 (ORCA group behaviour
through `pyrvo`). Goal: >= 5k steps/s single and >= 20k batched at 20 humans, on one core.

    python benchmarks/env.py [--seconds 1] [--rounds 5] [--no-peers] [--no-maps]

The map table (`--no-maps` leaves it out) times `vector_env` on each map scenario (`crowdzoo.scenarios.maps`) in
both settings, on its first B test episodes, beside the obstacle-free synthetic dataset in the same setting and B
(its anchor, measured in the same rounds): the ratio is what the map costs (obstacle ORCA on the roadmap online,
the range scan and the robot's edge collision test in both settings).

Every timer runs once per round, in the same order, for `--seconds`; rounds interleave so that load on the shared
machine hits every row alike. A row gives the median over rounds; a peer row gives crowdzoo's rate divided by
the peer's in each round, and the median of those ratios. The matched workload (agent count, radius 0.25 m, ORCA
time horizon 5 s, 10 neighbours, neighbour distance 10 m, dt 0.1 s, the crowd sees the robot, observations
computed where the env computes them) and what still differs are in benchmarks/peers.py.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import peers as P  # noqa: E402
from peers import crowd_episode  # noqa: E402,F401  (kept importable from here)

from crowdzoo.humans import SETTINGS  # noqa: E402

CROWDNAV = {5: 3400.0, 20: 162.0}
PEER_N = 20

# (label, crowdzoo timer name, peer label, peer timer name)
PAIRS = [
    ("raw world step, one env", "cz_world", "navground 0.7 World.run (C++ loop, no observation)", "ng_world"),
    ("Gymnasium env, one env", "cz_vector_1", "navground-learning NavgroundEnv", "ng_gym"),
    ("PettingZoo parallel env", "cz_parallel", "navground-learning parallel_env (robot only)", "ng_parallel"),
    ("64 envs", "cz_vector_64", "SyncVectorEnv of 64 NavgroundEnv", "ng_vector_64"),
    ("raw world step, one env", "cz_world", "ir-sim 2.12 env.step (pyrvo ORCA, no observation)", "irsim"),
]
MAP_B = (1, 64)
CZ_LABEL = {"cz_world": "World.step + observe, B = 1", "cz_vector_1": "vector_env, B = 1",
            "cz_parallel": "parallel_env", "cz_vector_64": "vector_env, B = 64"}


def build_maps() -> dict:
    """Timers of the map table: every map scenario × setting × B, and the synthetic anchor of each setting × B."""
    from crowdzoo.scenarios import MAP_DATASETS, get_episodes

    t = {}
    for name in ("synthetic",) + MAP_DATASETS:
        eps = get_episodes(name, "test")
        for setting, human_policy in SETTINGS.items():
            for B in MAP_B:
                t[f"map_{name}_{setting}_{B}"] = P.vector_timer([eps[i] for i in range(B)], human_policy)
    return t


def print_maps(rates: dict, rounds: int) -> None:
    from crowdzoo.scenarios import MAP_DATASETS

    print()
    print(f"Maps: vector_env on each map scenario's first B test episodes against the synthetic dataset (no map) in "
          f"the same setting and B, env-steps/s, medians of {rounds} interleaved rounds; ratio = map / synthetic in "
          f"each round, then its median")
    print("| scenario | setting | B | env-steps/s | synthetic env-steps/s | ratio (median) |")
    print("|---|---|---:|---:|---:|---:|")
    for name in MAP_DATASETS:
        for setting in SETTINGS:
            for B in MAP_B:
                m, a = rates[f"map_{name}_{setting}_{B}"], rates[f"map_synthetic_{setting}_{B}"]
                per = [x / y for x, y in zip(m, a)]
                print(f"| {name} | {setting} | {B} | {statistics.median(m):,.0f} | {statistics.median(a):,.0f} | "
                      f"{statistics.median(per):.2f}× |")


def build(peers: bool) -> dict:
    t = {}
    for n in (20, 60):
        t[f"vector_{n}_1"] = P.crowdzoo_vector(n, 1)
        t[f"vector_{n}_64"] = P.crowdzoo_vector(n, 64)
        t[f"parallel_{n}"] = P.crowdzoo_parallel(n)
    t["cz_world"] = P.crowdzoo_world(PEER_N, 1)
    if peers:
        t["ng_world"] = P.navground_world(PEER_N)
        t["ng_gym"] = P.navground_gym(PEER_N)
        t["ng_parallel"] = P.navground_parallel(PEER_N)
        t["ng_vector_64"] = P.navground_vector(PEER_N, 64)
        t["irsim"] = P.irsim_env(PEER_N)
    return t


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=1.0, help="seconds per timer per round")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--no-peers", action="store_true", help="time crowdzoo only")
    ap.add_argument("--no-maps", action="store_true", help="leave out the map scenarios' table")
    args = ap.parse_args()
    print(f"# python benchmarks/env.py --seconds {args.seconds} --rounds {args.rounds}  ({P.stamp()}, "
          f"NUMBA_NUM_THREADS={os.environ['NUMBA_NUM_THREADS']})", flush=True)
    timers = build(not args.no_peers)
    if not args.no_maps:
        timers.update(build_maps())
    rates = P.interleave(timers, args.seconds, args.rounds)
    med = {k: statistics.median(v) for k, v in rates.items()}
    alias = {"cz_vector_1": "vector_20_1", "cz_vector_64": "vector_20_64", "cz_parallel": "parallel_20"}

    print()
    print(f"crowdzoo, median of {args.rounds} interleaved rounds")
    print("| env | humans | B | env-steps/s (median) | CrowdNav anchor | ratio | goal |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for n in (20, 60):
        for name, B, key, goal in (("vector", 1, f"vector_{n}_1", 5000 if n == 20 else None),
                                   ("vector", 64, f"vector_{n}_64", 20000 if n == 20 else None),
                                   ("parallel", 1, f"parallel_{n}", None)):
            rate, anchor = med[key], CROWDNAV.get(n)
            ratio = f"{rate / anchor:.0f}×" if anchor else "–"
            print(f"| {name} | {n} | {B} | {rate:,.0f} | {anchor if anchor else '–'} | {ratio} | "
                  f"{'≥ %d' % goal if goal else '–'} |")
    print(f"| World.step + observe | {PEER_N} | 1 | {med['cz_world']:,.0f} | 162.0 | "
          f"{med['cz_world'] / 162.0:.0f}× | – |")
    if not args.no_maps:
        print_maps(rates, args.rounds)
    if args.no_peers:
        return

    print()
    print(f"Against peers, side by side: 1 robot + {PEER_N} ORCA pedestrians, dt 0.1 s; env-steps/s, medians of "
          f"{args.rounds} interleaved rounds; ratio = crowdzoo / peer in each round, then its median")
    print("| workload | crowdzoo | env-steps/s | peer | env-steps/s | ratio per round | median ratio | "
          "CrowdNav 162 (fixed) |")
    print("|---|---|---:|---|---:|---|---:|---:|")
    for label, cz, peer_label, peer in PAIRS:
        czr = rates[alias.get(cz, cz)]
        czm = statistics.median(czr)
        if peer not in rates:
            print(f"| {label} | {CZ_LABEL[cz]} | {czm:,.0f} | {peer_label}: {P.NOT_INSTALLED} | – | – | – | "
                  f"{czm / 162.0:.0f}× |")
            continue
        per = [a / b for a, b in zip(czr, rates[peer])]
        print(f"| {label} | {CZ_LABEL[cz]} | {czm:,.0f} | {peer_label} | {med[peer]:,.0f} | "
              f"{' '.join(f'{r:.2f}' for r in per)} | {statistics.median(per):.2f}× | {czm / 162.0:.0f}× |")
    print()
    print("What still differs between the workloads:")
    print(P.WORKLOAD_DIFFERENCES)


if __name__ == "__main__":
    main()
