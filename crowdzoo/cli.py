"""The `crowdzoo` command line: eval, render, figure, train, data, compare, plot, benchmark (and rollout, an alias
of eval)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from crowdzoo.config import FOLLOW_POINTS
from crowdzoo.humans import SETTINGS  # --setting -> the pedestrians' human_policy (re-exported)
from crowdzoo.scenarios import DATASETS, MAP_DATASETS


def _episodes(args):
    from crowdzoo.scenarios import get_episodes

    return get_episodes(args.dataset, getattr(args, "split", "test"), data_dir=getattr(args, "data_dir", None))


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--dataset", default="synthetic", choices=DATASETS)
    p.add_argument("--setting", default="online", choices=sorted(SETTINGS),
                   help="online: ORCA pedestrians that react; offline: replayed tracks")
    p.add_argument("--data-dir", default=None, help="ETH-UCY folder (else $CROWDZOO_DATA, else ~/.crowdzoo/data/eth_ucy)")
    p.add_argument("--backend", default="kinematic", choices=["kinematic", "mujoco"])


def _add_robot(p: argparse.ArgumentParser) -> None:
    from crowdzoo.config import ROBOTS

    p.add_argument("--robot", default="paper", choices=sorted(ROBOTS),
                   help="paper: HiCrowd's ideal unicycle; accel-limited: crowdzoo.config.ACCEL_LIMITED_ROBOT "
                        "(0.5 m/s^2, 3 rad/s^2), obeyed by both backends and the MPC")


_COST_FLAGS = {"safety": "--safety", "safety_weight": "--safety-weight", "margin": "--margin",
               "margin_weight": "--margin-weight", "lookahead": "--lookahead", "lookahead_weight": "--lookahead-weight"}
"""`MPCCost` field -> the flag that overrides it (`_add_cost`)."""


def _add_cost(p: argparse.ArgumentParser, who: str) -> None:
    """--cost NAME (a preset of crowdzoo.config.MPC_COSTS) and one typed flag per `MPCCost` field overriding it."""
    from crowdzoo.config import MPC_COSTS, SAFETY_TERMS

    p.add_argument("--cost", default=None, choices=sorted(MPC_COSTS),
                   help=f"{who}the MPC's safety cost: paper (HiCrowd's J_safe), nearest (the public code's), margin, "
                        "lookahead (crowdzoo.config.MPC_COSTS); the flags below override single fields of it")
    p.add_argument("--safety", default=None, choices=list(SAFETY_TERMS), help="MPC cost: over all observed "
                   "pedestrians or the nearest")
    for dest, metavar, text in (("safety_weight", "W", "weight of exp(d_c - d)"),
                                ("margin", "M", "distance (m) inside which the margin hinge adds"),
                                ("margin_weight", "K", "weight of the margin hinge, per m"),
                                ("lookahead", "S", "seconds past the horizon priced for closest approach"),
                                ("lookahead_weight", "W", "weight of the lookahead term")):
        p.add_argument(_COST_FLAGS[dest], type=float, default=None, metavar=metavar, help=f"MPC cost: {text}")


def _cost(args, base=None):
    """The `MPCCost` that --cost and the field flags ask for, or None when none was given. The field flags override
    --cost, or `base` (a policy's own cost) without it."""
    from crowdzoo.config import mpc_cost

    overrides = {dest: getattr(args, dest) for dest in _COST_FLAGS if getattr(args, dest, None) is not None}
    if getattr(args, "cost", None) is None and not overrides:
        return None
    return mpc_cost(args.cost if args.cost is not None else base, **overrides)


def _config(args):
    from crowdzoo.config import with_robot

    return with_robot(getattr(args, "robot", "paper"))


def cmd_eval(args) -> int:
    from crowdzoo.eval.metrics import format_table
    from crowdzoo.eval.runner import evaluate
    from crowdzoo.policies.base import make_policy

    from crowdzoo.eval.stats import confidence_intervals

    _check_video_args(args)
    if args.episodes is not None and args.episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {args.episodes}")
    if args.num_envs < 1:
        raise ValueError(f"--num-envs must be >= 1, got {args.num_envs}")
    if args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    episodes = _episodes(args)
    n = len(episodes) if args.episodes is None else min(args.episodes, len(episodes))
    subset = episodes[:n]  # one slice: a lazy set makes its episodes on access
    subset = subset if isinstance(subset, list) else list(subset)
    kwargs = _policy_kwargs(args)
    policy = make_policy(args.policy, **kwargs)
    if args.workers > 1 or args.address:
        from crowdzoo.eval.distributed import evaluate_sharded

        if kwargs.get("checkpoint") is not None:  # the tasks may run in another working directory
            kwargs["checkpoint"] = str(Path(kwargs["checkpoint"]).resolve())
        result = evaluate_sharded(args.policy, kwargs, subset, workers=args.workers, address=args.address,
                                  human_policy=SETTINGS[args.setting], backend=args.backend, config=_config(args),
                                  num_envs=args.num_envs, progress=not args.quiet, social=True)
    else:
        result = evaluate(policy, subset, human_policy=SETTINGS[args.setting], backend=args.backend,
                          config=_config(args), num_envs=args.num_envs, progress=not args.quiet, social=True)
    robot = "" if getattr(args, "robot", "paper") == "paper" else f", {args.robot} robot"
    title = f"{args.policy} on {args.dataset} ({args.setting}, {n} {args.split} episodes, {args.backend}{robot})"
    ci = confidence_intervals(result.records)
    print(format_table({args.policy: result.metrics}, title, intervals={args.policy: ci}))
    from crowdzoo.eval.social import format_social_table

    print()
    print(format_social_table({args.policy: result.metrics}, "social-navigation metrics (crowdzoo.eval.social)",
                              intervals={args.policy: ci}))
    if args.json:
        out = {
            "policy": args.policy,
            **_policy_meta(policy),
            "dataset": args.dataset,
            "split": args.split,
            "setting": args.setting,
            "backend": args.backend,
            "robot": getattr(args, "robot", "paper"),
            "episodes": n,
            **_manifest_meta(args.dataset),
            "metrics": result.metrics,
            "ci95": ci,
            "records": [r.to_json() for r in result.records],
        }
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=1, allow_nan=True))
        print(f"wrote {args.json}")
    if getattr(args, "video", None) is not None:
        _write_episode_video(args, subset[0])
    return 0


def _check_video_args(args) -> None:
    """Refuse a bad --video / --size / --fps before anything runs."""
    from crowdzoo.viz.video import VIDEO_FORMATS

    if getattr(args, "video", None) is None:
        return
    if Path(args.video).suffix.lower() not in VIDEO_FORMATS:
        raise ValueError(f"--video {args.video!r}: the file must end in one of {list(VIDEO_FORMATS)}")
    if args.size is not None and min(args.size) < 8:
        raise ValueError(f"--size must be two integers >= 8 (width, height), got {list(args.size)}")
    if not args.fps > 0:
        raise ValueError(f"--fps must be positive, got {args.fps}")


def _write_episode_video(args, episode) -> None:
    """`crowdzoo eval --video`: `episode` once more in a single env through the same loop, every step drawn (MuJoCo's
    offscreen frames on the MuJoCo backend, crowdzoo's 2-D frames on the kinematic one)."""
    from crowdzoo.eval.recorders import video_recorder
    from crowdzoo.eval.runner import evaluate
    from crowdzoo.policies.base import make_policy
    from crowdzoo.viz.video import write_video

    video = video_recorder(args.backend, camera=args.camera, size=args.size)
    evaluate(make_policy(args.policy, **_policy_kwargs(args)), [episode], human_policy=SETTINGS[args.setting],
             backend=args.backend, config=_config(args), num_envs=1, recorders=[video], progress=not args.quiet,
             desc=f"video {args.policy}")
    write_video(video.frames, args.video, fps=args.fps)
    print(f"wrote {args.video}: {episode.name}, {len(video.frames)} frames, {video.outcome} ({args.backend})")


def _policy_meta(policy) -> dict:
    """What an eval JSON records of the policy: its checkpoint (path and sha256, null without weights), and where
    it has them, its follow point and MPC cost (`MPCCost.to_record`)."""
    import hashlib

    out: dict = {"checkpoint": None}
    path = getattr(policy, "checkpoint", None)
    if path is not None:
        path = Path(path)
        try:
            shown = str(path.resolve().relative_to(Path.cwd().resolve()))
        except ValueError:
            shown = str(path)
        out = {"checkpoint": shown, "checkpoint_sha256": hashlib.sha256(path.read_bytes()).hexdigest()}
    if getattr(policy, "follow", None) is not None:
        out["follow"] = policy.follow
    if getattr(policy, "cost", None) is not None:
        out["mpc_cost"] = policy.cost.to_record()
    return out


def _manifest_meta(dataset: str) -> dict:
    """{"manifest_version": N} for ETH-UCY results (its episodes depend on the manifest), else {}."""
    if dataset != "eth_ucy":
        return {}
    from crowdzoo.scenarios.eth_ucy import MANIFEST_VERSION

    return {"manifest_version": MANIFEST_VERSION}


LEARNED = ("hicrowd", "sarl", "crowdattn")
"""Policies with weights, the ones `--checkpoint` applies to."""


def _policy_kwargs(args, *, several: bool = False) -> dict:
    """Factory keyword arguments of `args.policy`. With `several` (`crowdzoo figure`) `--checkpoint` goes to the
    learned policies only; otherwise a checkpoint for a policy without weights is an error."""
    import inspect

    from crowdzoo.policies.base import policy_factory, policy_preset

    kw = {}
    try:
        params = inspect.signature(policy_factory(args.policy)).parameters
    except (TypeError, ValueError):
        params = {}
    if getattr(args, "robot", "paper") != "paper" and "config" in params:
        kw["config"] = _config(args)  # planners that know the robot plan within its limits; the world enforces them
    for flag, key, value in (("--follow", "follow", getattr(args, "follow", None)),
                             ("--cost and its field flags", "cost",
                              _cost(args, policy_preset(args.policy).get("cost")))):
        if value is None:
            continue
        if key in params:
            kw[key] = value
        elif not several:
            raise ValueError(f"{flag} apply to the MPC policies and hicrowd (cost); {args.policy!r} takes no {key}")
    if getattr(args, "checkpoint", None):
        if args.policy in LEARNED:
            kw["checkpoint"] = args.checkpoint
        elif not several:
            raise ValueError(f"--checkpoint applies to the learned policies {list(LEARNED)}; {args.policy!r} has no "
                             "weights")
    if args.policy in LEARNED:
        kw.setdefault("dataset", args.dataset)
        kw.setdefault("setting", args.setting)
    return kw


def _test_episode(args):
    """Test episode number `args.episode` of `args.dataset`."""
    episodes = _episodes(args)
    if not 0 <= args.episode < len(episodes):
        raise ValueError(f"episode index {args.episode} out of range [0, {len(episodes)})")
    return episodes[args.episode]


def cmd_render(args) -> int:
    from crowdzoo.eval.recorders import Frames
    from crowdzoo.eval.runner import evaluate
    from crowdzoo.policies.base import make_policy
    from crowdzoo.viz.video import write_video

    out = Path(args.out or f"{args.dataset}_{args.setting}_{args.policy}_{args.episode:04d}.gif")
    _check_video_args(argparse.Namespace(video=str(out), size=None, fps=args.fps))
    episode = _test_episode(args)
    frames = Frames()
    evaluate(make_policy(args.policy, **_policy_kwargs(args)), [episode], human_policy=SETTINGS[args.setting],
             backend=args.backend, config=_config(args), num_envs=1, recorders=[frames], progress=not args.quiet,
             desc=f"render {args.policy}")
    write_video(frames.frames, out, fps=args.fps)
    print(f"wrote {out}: {len(frames.frames)} frames, {frames.outcome}")
    return 0


def cmd_figure(args) -> int:
    from crowdzoo.eval.recorders import EpisodeRuns
    from crowdzoo.eval.runner import evaluate
    from crowdzoo.policies.base import make_policy
    from crowdzoo.viz.compare import comparison_figure

    episode = _test_episode(args)
    runs = {}
    for name in args.policies.split(","):
        args.policy = name
        rec = EpisodeRuns()
        evaluate(make_policy(name, **_policy_kwargs(args, several=True)), [episode],
                 human_policy=SETTINGS[args.setting], backend=args.backend, config=_config(args), num_envs=1,
                 recorders=[rec], progress=not args.quiet, desc=f"figure {name}")
        runs[_DISPLAY.get(name, name)] = rec.runs[0]
    out = comparison_figure(runs, episode, args.out, snapshots=args.snapshots,
                            title=f"{episode.name} ({args.setting})")
    print(f"wrote {out}: " + ", ".join(f"{k} {r.outcome}" for k, r in runs.items()))
    return 0


_DISPLAY = {"hicrowd": "HiCrowd", "mpc": "MPC", "orca": "ORCA", "sarl": "SARL", "crowdattn": "CrowdAttn",
            "straight": "Straight"}


def cmd_data_stats(args) -> int:
    if args.dataset == "eth_ucy":
        from crowdzoo.scenarios import eth_ucy

        print(eth_ucy.format_stats(eth_ucy.stats(args.split, data_dir=args.data_dir), args.split))
    elif args.dataset in MAP_DATASETS:
        from crowdzoo.scenarios import maps

        print(maps.format_stats(maps.stats(args.dataset, args.split)))
    else:
        from crowdzoo.scenarios.synthetic import format_stats, stats

        print(format_stats(stats(args.split)))
    return 0


def cmd_compare(args) -> int:
    """`crowdzoo compare A.json B.json`: two eval runs on the same episodes, tested pairwise."""
    from crowdzoo.eval.stats import format_comparison, paired_comparison

    a, b = (_read_eval_json(path) for path in (args.a, args.b))
    for key in ("dataset", "split", "setting", "backend"):
        default = "test" if key == "split" else None  # results written before the val split are test runs
        if a.get(key, default) != b.get(key, default):
            raise ValueError(f"the runs differ in {key} ({a.get(key, default)!r} against {b.get(key, default)!r}): "
                             "not the same episodes")
    name_a = args.name_a or a.get("policy", "A")
    name_b = args.name_b or b.get("policy", "B")
    if name_a == name_b:  # the same policy twice (two checkpoints, say): the file names tell them apart
        name_a, name_b = f"A ({Path(args.a).stem})", f"B ({Path(args.b).stem})"
    comparison = paired_comparison(a["records"], b["records"])
    print(f"**{name_b} against {name_a} on {a.get('dataset')} ({a.get('setting')}, {len(a['records'])} paired "
          f"episodes, {a.get('backend')})**\n")
    print(format_comparison(comparison, name_a, name_b))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps({"a": str(args.a), "b": str(args.b), "comparison": comparison},
                                              indent=1, allow_nan=True))
        print(f"wrote {args.json}")
    return 0


PLOT_DEFAULT = ("SR", "SPL", "personal_space_time", "min_ttc", "jerk", "group_intrusions", "ped_extra_time")
"""`crowdzoo plot`'s metrics without --metrics (ped_extra_time only where a run has it: online runs)."""


def _read_eval_json(path: str, need: tuple[str, ...] = ("records",)) -> dict:
    """A `crowdzoo eval --json` file, or a one-line error naming the file."""
    try:
        data = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"{path} does not exist (write one with crowdzoo eval --json {path})") from None
    except IsADirectoryError:
        raise ValueError(f"{path} is a folder, not a crowdzoo eval --json file") from None
    except UnicodeDecodeError:
        raise ValueError(f"{path} is not JSON (not text)") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path} is not JSON (line {exc.lineno}: {exc.msg})") from None
    if not isinstance(data, dict) or any(not isinstance(data.get(k), (dict, list)) for k in need):
        what = "per-episode records" if need == ("records",) else " and ".join(need)
        raise ValueError(f"{path} holds no {what}; it must be a crowdzoo eval --json file")
    return data


def cmd_plot(args) -> int:
    """`crowdzoo plot A.json B.json ... --out fig.png`: the runs' metrics side by side with their intervals."""
    from crowdzoo.eval.social import known_metrics, metric_label
    from crowdzoo.viz.plots import FIGURE_FORMATS, metric_figure

    if Path(args.out).suffix.lower() not in FIGURE_FORMATS:
        raise ValueError(f"--out {args.out!r}: the figure must end in one of {list(FIGURE_FORMATS)}")
    if args.columns < 1:
        raise ValueError(f"--columns must be >= 1, got {args.columns}")
    runs = [_read_eval_json(path, ("metrics", "ci95")) for path in args.runs]
    present = set().union(*(r["metrics"] for r in runs))
    if args.metrics is None:
        metrics = [m for m in PLOT_DEFAULT if m in present or m != "ped_extra_time"]
    else:
        metrics = [m.strip() for m in args.metrics.split(",") if m.strip()]
        unknown = [m for m in metrics if m not in known_metrics()]
        if unknown or not metrics:
            raise ValueError(f"--metrics: unknown {unknown or 'empty list'}; valid metrics are {known_metrics()}")
    missing = [m for m in metrics if m not in present]
    if missing:
        raise ValueError(f"no run has {missing} (files written before the social metrics, or offline runs for "
                         "ped_*: rerun crowdzoo eval --json)")
    if args.names is not None:
        names = [n.strip() for n in args.names.split(",")]
        if len(names) != len(runs) or not all(names) or len(set(names)) != len(names):
            raise ValueError(f"--names needs {len(runs)} distinct comma-separated labels, got {args.names!r}")
    else:
        names = [str(r.get("policy", f"run {i}")) for i, r in enumerate(runs)]
        for key in ("setting", "dataset", "backend", "robot"):
            if len(set(names)) == len(names):
                break
            if len({r.get(key) for r in runs}) > 1:
                names = [f"{n} ({r.get(key)})" for n, r in zip(names, runs)]
        if len(set(names)) != len(names):
            names = [f"{n} [{i + 1}]" for i, n in enumerate(names)]
    values = {name: {m: (r["metrics"].get(m), r["ci95"].get(m)) for m in metrics if m in r["metrics"]}
              for name, r in zip(names, runs)}
    out = metric_figure(values, metrics, args.out, labels={m: metric_label(m) for m in metrics}, title=args.title,
                        columns=args.columns)
    print(f"wrote {out}: {len(metrics)} metrics of {len(runs)} runs ({', '.join(names)})")
    return 0


def cmd_data_reachability(args) -> int:
    from crowdzoo.eval.reachability import format_summary, reachability_summary
    from crowdzoo.scenarios import get_episodes

    if args.episodes is not None and args.episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {args.episodes}")
    episodes = get_episodes(args.dataset, args.split, data_dir=args.data_dir)
    if args.episodes is not None:
        episodes = [episodes[i] for i in range(min(int(args.episodes), len(episodes)))]
    summary = reachability_summary(episodes, resolution=args.resolution, bound=not args.estimate,
                                   progress=not args.quiet)
    if args.json:
        meta = {"dataset": args.dataset, "split": args.split, **_manifest_meta(args.dataset)}
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps({**meta, **summary}, indent=1))
    print(format_summary(summary, f"offline reachability, {args.dataset} {args.split}"))
    return 0


TRAINERS = {
    "hicrowd": "crowdzoo.train.hicrowd",
    "sarl": "crowdzoo.train.sarl",
    "crowdattn": "crowdzoo.train.crowdattn",
}
"""method -> module with `main(args) -> int`."""


def cmd_train(args) -> int:
    from crowdzoo._optional import import_train_module

    only_hicrowd = [f for f, v in (("--algo", args.algo), ("--lambda-f", args.lambda_f), ("--recipe", args.recipe),
                                   ("--prior", args.prior),
                                   ("--prior-anchor", args.prior_anchor), ("--hold", args.hold),
                                   ("--cost", args.cost),
                                   *((flag, getattr(args, dest)) for dest, flag in _COST_FLAGS.items()))
                    if v is not None]
    if args.method != "hicrowd" and only_hicrowd:
        print(f"crowdzoo train {args.method}: {', '.join(only_hicrowd)} only apply to hicrowd", file=sys.stderr)
        return 2
    args.mpc_cost = _cost(args)
    if args.seeds is not None:
        seeds_mod = import_train_module("crowdzoo.train.seeds", "training")
        seeds_mod.report(seeds_mod.train_seeds(args.method, args, seeds_mod.parse_seeds(args.seeds),
                                               workers=args.workers, address=args.address))
        return 0
    if args.workers != 1 or args.address:
        raise ValueError("--workers and --address run several --seeds at once; give --seeds too")
    return int(import_train_module(TRAINERS[args.method], "training").main(args) or 0)


def cmd_rollout(args) -> int:
    """`crowdzoo rollout ARGS` is `crowdzoo eval --backend mujoco ARGS` (a --backend in ARGS wins)."""
    return cmd_eval(build_parser().parse_args(["eval", "--backend", "mujoco", *args.eval_args]))


def benchmark_eval(argv: list[str]) -> tuple[dict, str]:
    """One cell of `crowdzoo benchmark`: ``crowdzoo eval ARGV`` in this process. Returns its ``--json`` file's
    contents and what it printed; a failing eval raises RuntimeError with its message."""
    import contextlib
    import io

    i = argv.index("--json")
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    if rc != 0:
        raise RuntimeError(f"crowdzoo {' '.join(argv)} exited {rc}: {err.getvalue().strip()}")
    return json.loads(Path(argv[i + 1]).read_text()), out.getvalue()


def cmd_benchmark(args) -> int:
    """`crowdzoo benchmark`: the grid of docs/results.md (`crowdzoo.eval.benchmark`), resumable, on Ray workers."""
    import tempfile

    from crowdzoo.eval.benchmark import RESULTS, REPO, format_report, read_cells, run_benchmark

    only = [s for part in (args.only or []) for s in part.split(",") if s]
    cells = read_cells(Path(args.results) if args.results else RESULTS, only)
    if not cells:
        raise ValueError(f"no cells: no result files{' matching ' + repr(only) if only else ''} in "
                         f"{args.results or RESULTS}")
    if args.machine_workers < 1:
        raise ValueError(f"--machine-workers must be >= 1, got {args.machine_workers}")
    if args.scaling:
        walls = {}
        for w in (1, 2):
            with tempfile.TemporaryDirectory(prefix="crowdzoo_scaling_") as tmp:
                r = run_benchmark(cells, tmp, benchmark_eval, split=args.split, episodes=args.episodes, workers=w,
                                  address=args.address if w > 1 else None, force=True, progress=not args.quiet,
                                  data_dir=args.data_dir)
            walls[w] = r.wall
            print(f"{w} worker{'s' if w > 1 else ''} ({'Ray' if r.ray else 'in process'}): {r.wall:.1f} s wall, "
                  f"{sum(c.seconds for c in r.cells):.1f} s of cell time")
        print(f"1 -> 2 workers: {walls[1] / walls[2]:.2f}x faster ({len(cells)} cells, Ray start-up included)")
        return 0
    if args.out:
        out = Path(args.out)
    elif args.split == "test" and args.episodes is None:
        out = RESULTS  # the full test pass: the files docs/results.md is written from
    else:
        out = REPO / "runs" / "benchmark" / (args.split + (f"_{args.episodes}ep" if args.episodes else ""))
    result = run_benchmark(cells, out, benchmark_eval, split=args.split, episodes=args.episodes,
                           workers=args.workers, address=args.address, force=args.force, progress=not args.quiet,
                           data_dir=args.data_dir)
    print(format_report(result, cpus_per_machine=args.machine_workers))
    print(f"results in {out}")
    failed = [r for r in result.cells if r.error is not None]
    tables = REPO / "docs" / "tables.py"
    if not args.no_tables and out.resolve() == RESULTS.resolve() and tables.is_file():
        import importlib.util

        spec = importlib.util.spec_from_file_location("crowdzoo_docs_tables", tables)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = mod
        spec.loader.exec_module(mod)
        mod.main([])
        print("tables regenerated (docs/tables.py)")
    elif not args.no_tables:
        print("tables not regenerated: they are written from the full test run in docs/results/")
    return 1 if failed else 0


def build_parser() -> argparse.ArgumentParser:
    from crowdzoo import __version__

    p = argparse.ArgumentParser(prog="crowdzoo", description="Robot navigation in dense crowds.")
    p.add_argument("--version", action="version", version=f"crowdzoo {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    e = sub.add_parser("eval", help="evaluate a robot policy on a test set and print the metrics table")
    e.add_argument("--policy", required=True)
    _add_common(e)
    _add_robot(e)
    e.add_argument("--split", default="test", choices=["val", "test"],
                   help="val: choose constants, checkpoints and recipes here; test: report, once per shipped method")
    e.add_argument("--episodes", type=int, default=None, help="first N episodes of the split (default: all)")
    e.add_argument("--seed", type=int, default=0, help="seed of stochastic policies")
    e.add_argument("--json", default=None, help="write metrics and per-episode records here")
    e.add_argument("--num-envs", type=int, default=16, help="episodes run side by side")
    e.add_argument("--workers", type=int, default=1,
                   help="Ray tasks the episodes are sharded over (a local cluster of that many CPUs; records equal "
                        "one process's; needs crowdzoo[ray])")
    e.add_argument("--address", default=None, help="an existing Ray cluster to run the --workers tasks on")
    e.add_argument("--checkpoint", default=None, help="policy weights (learned policies)")
    e.add_argument("--follow", default=None, choices=list(FOLLOW_POINTS),
                   help="mpc policies: where the MPC aims (goal, carrot 1 m ahead, or the space-time plan's point)")
    _add_cost(e, "")
    e.add_argument("--quiet", action="store_true", help="no progress bar")
    e.add_argument("--video", default=None, metavar="PATH",
                   help="also write the first episode here (.mp4 or .gif), run once more in a single env: MuJoCo's "
                        "offscreen frames with --backend mujoco, crowdzoo's 2-D frames (as `render`) otherwise")
    e.add_argument("--camera", default="track", choices=["track", "top"], help="MuJoCo camera of --video")
    e.add_argument("--size", type=int, nargs=2, default=None, metavar=("W", "H"),
                   help="--video frame size in pixels (default 640 480 for MuJoCo, 480 480 for the 2-D frames)")
    e.add_argument("--fps", type=int, default=10, help="--video frame rate (10 = real time)")
    e.set_defaults(func=cmd_eval)

    r = sub.add_parser("render", help="write one test episode as a GIF or MP4")
    r.add_argument("--policy", default="orca")
    _add_common(r)
    _add_robot(r)
    r.add_argument("--episode", type=int, default=0)
    r.add_argument("--out", default=None, help="output .gif or .mp4")
    r.add_argument("--fps", type=int, default=10)
    r.add_argument("--checkpoint", default=None)
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=cmd_render)

    f = sub.add_parser("figure", help="one test episode run by several methods side by side (HiCrowd Fig. 3)")
    f.add_argument("--policies", default="hicrowd,mpc,orca", help="comma-separated policy names")
    _add_common(f)
    _add_robot(f)
    f.add_argument("--episode", type=int, default=0)
    f.add_argument("--snapshots", type=int, default=4)
    f.add_argument("--out", default="comparison.png")
    f.add_argument("--checkpoint", default=None)
    f.add_argument("--quiet", action="store_true", help="no progress bars")
    f.set_defaults(func=cmd_figure)

    t = sub.add_parser("train", help="train a learned robot policy (hicrowd, sarl, crowdattn)")
    t.add_argument("method", choices=list(TRAINERS))
    t.add_argument("--algo", default=None, help="hicrowd: sac or ppo")
    _add_common(t)
    t.add_argument("--lambda-f", type=float, default=None, help="hicrowd: weight of the crowd-following reward")
    t.add_argument("--transitions", type=int, default=None,
                   help="training transitions, exactly: a multiple of what the trainer collects at once (B envs; "
                        "PPO: B envs x its steps per update); default: the method's")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--seeds", default=None, metavar="0,1,2",
                   help="one run per seed (each in <out>/seed<S>/; seeds.json beside them ranks them on val)")
    t.add_argument("--workers", type=int, default=1, help="with --seeds: Ray tasks run that many seeds at once")
    t.add_argument("--address", default=None, help="with --seeds: an existing Ray cluster to run them on")
    t.add_argument("--num-envs", type=int, default=None)
    t.add_argument("--out", default=None, help="run folder (default runs/<method>/<dataset>_<setting>_<time>/; "
                   "never inside the shipped policies/): policy.pt, policy_last.pt, policy.md, curve, train.json, tb/")
    t.add_argument("--eval-episodes", type=int, default=None,
                   help="validation episodes per learning-curve point, evenly spaced in the val split (the kept "
                        "point is chosen on them; training uses the whole train split)")
    t.add_argument("--recipe", default=None, choices=["recommended", "paper"],
                   help="hicrowd: recommended (default; the plan prior anchored to it over the lookahead cost, the best "
                        "on val) or paper (HiCrowd's equations: the goal prior over the paper's J_safe); the flags "
                        "below override single parts of it")
    t.add_argument("--prior", default=None, choices=["goal", "carrot", "plan", "none"],
                   help="hicrowd SAC: the actor learns a residual on aiming at the goal (default), on aiming 1 m "
                        "ahead towards it (carrot), on the space-time planner's point (plan), or from scratch (none)")
    t.add_argument("--prior-anchor", type=float, default=None, metavar="W",
                   help="hicrowd SAC: weight (per m^2) of an L2 pull of the follow point towards the prior's (default 0)")
    t.add_argument("--hold", default=None, choices=["point", "residual"],
                   help="hicrowd SAC: what a decision holds for its 10 control steps: the follow point (default) or, "
                        "with --prior plan, its offset from the plan prior, replanned every step")
    _add_cost(t, "hicrowd: ")
    t.add_argument("--quiet", action="store_true")
    t.set_defaults(func=cmd_train)

    # The old name of `eval --backend mujoco`. Its parser knows no option ('+' is its only prefix), so it keeps every
    # argument as is and hands them to eval's parser: it has all of eval's flags and no loop of its own.
    ro = sub.add_parser("rollout", prefix_chars="+", add_help=False,
                        help="alias of `crowdzoo eval --backend mujoco` (headless evaluation, --json, --video)")
    ro.add_argument("eval_args", nargs="*", help="crowdzoo eval's arguments")
    ro.set_defaults(func=cmd_rollout)

    c = sub.add_parser("compare", help="two eval --json runs on the same episodes: paired tests (McNemar, bootstrap)")
    c.add_argument("a", help="the first run's crowdzoo eval --json file")
    c.add_argument("b", help="the second run's, on the same episodes")
    c.add_argument("--name-a", default=None, help="label of the first run (default: its policy)")
    c.add_argument("--name-b", default=None, help="label of the second run")
    c.add_argument("--json", default=None, help="also write the comparison here")
    c.set_defaults(func=cmd_compare)

    pl = sub.add_parser("plot", help="several eval --json runs side by side, one panel per metric, with the 95 %% "
                                     "intervals")
    pl.add_argument("runs", nargs="+", help="crowdzoo eval --json files, drawn in this order")
    pl.add_argument("--out", required=True, help="the figure (.png, .pdf or .svg)")
    pl.add_argument("--metrics", default=None, help="comma-separated metrics (default: " + ",".join(PLOT_DEFAULT)
                    + "; ped_extra_time where a run is online)")
    pl.add_argument("--names", default=None, help="comma-separated labels of the runs (default: their policies)")
    pl.add_argument("--title", default=None, help="the figure's title")
    pl.add_argument("--columns", type=int, default=4, help="panels per row")
    pl.set_defaults(func=cmd_plot)

    b = sub.add_parser("benchmark", help="the grid behind docs/results.md (every docs/results/*.json run), resumable, "
                                         "in process or on Ray workers; then the tables")
    b.add_argument("--split", default="test", choices=["val", "test"],
                   help="test (default): the report pass behind docs/results.md, written to docs/results/; val: "
                        "the same cells on the validation split, written to runs/benchmark/val/")
    b.add_argument("--episodes", type=int, default=None,
                   help="first N episodes of each cell, a quick run (written to runs/benchmark/<split>_<N>ep/)")
    b.add_argument("--only", action="append", default=None, metavar="SUBSTRING",
                   help="only the cells whose file name contains this (repeatable, or comma-separated)")
    b.add_argument("--workers", type=int, default=1,
                   help="Ray workers (a local cluster of that many CPUs; one cell per task); 1: in this process")
    b.add_argument("--address", default=None, help="an existing Ray cluster to run the cells on")
    b.add_argument("--out", default=None, help="where the cells' JSON and text go (default: see --split)")
    b.add_argument("--results", default=None, help="the result files that define the cells (default docs/results)")
    b.add_argument("--force", action="store_true", help="rerun every cell, up to date or not")
    b.add_argument("--scaling", action="store_true",
                   help="run the chosen cells afresh with 1 then 2 workers (into a temporary folder) and print the "
                        "speed-up; writes no results")
    b.add_argument("--machine-workers", type=int, default=1, metavar="W",
                   help="workers per machine in the cluster estimate printed at the end")
    b.add_argument("--no-tables", action="store_true", help="do not regenerate the tables")
    b.add_argument("--data-dir", default=None, help="ETH-UCY folder (else $CROWDZOO_DATA)")
    b.add_argument("--quiet", action="store_true", help="no progress bar")
    b.set_defaults(func=cmd_benchmark)

    d = sub.add_parser("data", help="dataset tools")
    dsub = d.add_subparsers(dest="data_command", required=True)
    ds = dsub.add_parser("stats", help="pedestrians per episode, episode length and speeds, beside the paper's")
    ds.add_argument("--dataset", default="synthetic", choices=DATASETS)
    ds.add_argument("--split", default="test", choices=["train", "val", "test"])
    ds.add_argument("--data-dir", default=None)
    ds.set_defaults(func=cmd_data_stats)
    dr = dsub.add_parser("reachability", help="offline episodes any robot with v <= v_max could solve: the SR ceiling")
    dr.add_argument("--dataset", default="synthetic", choices=DATASETS)
    dr.add_argument("--split", default="test", choices=["train", "val", "test"])
    dr.add_argument("--data-dir", default=None)
    dr.add_argument("--episodes", type=int, default=None, help="only the first N episodes of the split")
    dr.add_argument("--resolution", type=float, default=0.05, help="grid cell size (m)")
    dr.add_argument("--estimate", action="store_true",
                    help="cell centres as points (converges with resolution) instead of the sound upper bound")
    dr.add_argument("--json", default=None, help="also write the summary and every episode's result here")
    dr.add_argument("--quiet", action="store_true")
    dr.set_defaults(func=cmd_data_reachability)
    return p


def main(argv: list[str] | None = None) -> int:
    from crowdzoo.mujoco.scene import HeadlessGLError  # imports no mujoco

    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command in ("eval", "rollout", "render", "figure", "train") and not getattr(args, "quiet", False):
        from crowdzoo._jit import first_run_notice

        first_run_notice()
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError, ModuleNotFoundError, TypeError, HeadlessGLError) as exc:
        print(f"crowdzoo: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
