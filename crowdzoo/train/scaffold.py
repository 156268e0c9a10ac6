"""The trainer scaffold: what every `crowdzoo train METHOD` run shares (HiCrowd SAC and PPO, SARL, CrowdAttn).

A trainer builds its learner and hands the rest to a `TrainRun`::

    run = TrainRun("sarl", dataset="synthetic", setting="online", transitions=40_000, unit=16,
                   unit_text="16 envs stepped together", seed=0, eval_episodes=20, command="crowdzoo train sarl ...")
    with run:                              # a crash leaves train.json (status "failed: ...") and the curve so far
        run.point(0, make_policy, gradient_steps=n0, state=get_state)        # the start
        while ...:                         # train, then
            run.advance(n)                 # the progress bar over the transitions asked for
            if run.due(n):
                run.point(n, make_policy, gradient_steps=g, state=get_state)
        summary = run.finish(get_state(), kind="sarl", meta={...}, rows=[...], final=(make_policy, g))

What a `TrainRun` owns:

- **seeding**: Python's, NumPy's and torch's generators from the seed, one torch thread;
- **the budget**: a run trains exactly the transitions asked for, so they must be a whole number of the
  trainer's collection unit (`check_budget`: SAC and SARL step B envs at once, PPO collects B × S per update);
- **the episodes**: training uses the dataset's whole *train* split; the curve runs on `eval_episodes` evenly
  spaced episodes of its *val* split (`common.evenly_spaced`, so ETH-UCY's scene-ordered val gives every scene),
  which is where every choice is made; the test split is never seen here;
- **the curve**: each point runs the val episodes once through `crowdzoo.eval.runner.evaluate` (the one
  episode loop, as ``crowdzoo eval``) with the deployable policy built from the current weights, and records
  its metrics (SR, CR, TR, NT, PL, MP, FF), the transitions and the gradient steps behind those weights.
  Evaluation leaves the training's random generators as it found them;
- **the kept point** (`SELECTION`, `select`), TensorBoard scalars (`tb/`), the progress bar;
- **the run folder** (`run_folder`): ``runs/<method>/<dataset>_<setting>_<YYYYmmdd-HHMMSS>/`` unless ``--out``
  says otherwise, never inside the shipped ``policies/`` folder, holding ``policy.pt`` (the kept weights),
  ``policy_last.pt`` (the final ones), ``curve.json``, ``curve.png``, ``train.json``, ``policy.md`` (the model
  card, `crowdzoo.train.card`) and ``tb/``.
"""

from __future__ import annotations

import json
import math
import random
import shlex
import time
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from crowdzoo.config import DEFAULT, Config
from crowdzoo.train import common
from crowdzoo.train.card import describe

SELECTION = ("the best validation success rate (SR) among the curve points whose weights at least one gradient step "
             "has changed, ties broken by the lower navigation time (NT), the latest point winning full ties")
"""Which curve point's weights ``policy.pt`` keeps, for every method (`select`). The curve runs on val-split
episodes, never the test set. Weights that no gradient step has touched (HiCrowd's untrained actor with
its prior, a SAC actor before its first update, PPO's initial network) are never kept, however well they score;
when no trained point beats the start, the run says so (`Selection.warning`)."""

CURVE_METRICS = ("SR", "CR", "TR", "NT", "PL", "MP", "FF")
"""The metrics of a curve point (`crowdzoo.eval.metrics.aggregate`)."""


# ---------------------------------------------------------------------------------------------------- selection


def selection_key(point: dict) -> tuple[float, float]:
    """The order of curve points under `SELECTION` (higher is better): (SR, −NT), NT being NaN without successes
    (then −inf)."""
    nt = point.get("NT")
    nt = math.inf if nt is None or not math.isfinite(nt) else float(nt)
    return (float(point["SR"]), -nt)


class Selection:
    """The outcome of `select`: `index` of the kept point in the curve, `point` itself, `warning` (None or a line)."""

    def __init__(self, index: int, point: dict, warning: str | None):
        self.index, self.point, self.warning = index, point, warning


def select(points: Sequence[dict]) -> Selection:
    """The curve point `SELECTION` keeps, from points {"transitions", "gradient_steps", "SR", "NT", ...} in
    training order. Raises ValueError when no point has a gradient step behind it (nothing may be kept)."""
    trained = [i for i, p in enumerate(points) if p["gradient_steps"] > 0]
    if not trained:
        raise ValueError("no curve point has weights that a gradient step has changed; nothing can be kept "
                         "(train for more transitions)")
    best = trained[0]
    for i in trained[1:]:
        if selection_key(points[i]) >= selection_key(points[best]):
            best = i  # the latest wins ties
    start = points[0]
    later = [i for i in trained if i > 0]
    beat = any(selection_key(points[i]) > selection_key(start) for i in later)
    warning = None
    if not beat:
        whose = "the untrained start" if start["gradient_steps"] == 0 else "the start"
        kept = "the start itself" if best == 0 else f"the best trained point ({describe(points[best])})"
        warning = f"no trained point beat {whose} ({describe(start)}); policy.pt keeps {kept}"
    return Selection(best, points[best], warning)


# ---------------------------------------------------------------------------------------------------- folders, budget


def check_out(path: str | Path) -> Path:
    """`path`, unless it lies inside the shipped policies folder (`crowdzoo.paths.policies_dir`): ValueError."""
    from crowdzoo.paths import policies_dir

    p = Path(path)
    shipped = policies_dir().resolve()
    full = p.resolve()
    if full == shipped or shipped in full.parents:
        raise ValueError(f"--out {p} lies inside the shipped policies folder {shipped}; a run writes elsewhere "
                         "(default runs/<method>/<dataset>_<setting>_<time>/)")
    return p


def run_folder(method: str, dataset: str, setting: str, out: str | Path | None = None) -> Path:
    """The run folder: `out`, else ``runs/<method>/<dataset>_<setting>_<YYYYmmdd-HHMMSS>`` (a ``-2``, ``-3``, ...
    suffix when that exists). Refuses a folder inside the shipped policies (`check_out`) or one that already holds
    a run (its train.json)."""
    if out is None:
        base = Path("runs") / method / f"{dataset}_{setting}_{time.strftime('%Y%m%d-%H%M%S')}"
        path, i = base, 2
        while path.exists():
            path, i = base.with_name(f"{base.name}-{i}"), i + 1
    else:
        path = Path(out)
    check_out(path)
    if (path / "train.json").exists():
        raise ValueError(f"--out {path} already holds a run ({path / 'train.json'}); pick another folder")
    return path


def check_budget(transitions: int, unit: int, unit_text: str) -> int:
    """`transitions` if it is a positive multiple of `unit` (what the trainer collects at once, e.g. "16 envs ×
    30 steps per PPO update"), else ValueError naming the two nearest budgets that are."""
    t, u = int(transitions), int(unit)
    if t < 1:
        raise ValueError(f"--transitions must be positive, got {t}")
    if t % u:
        lo, hi = (t // u) * u, (t // u + 1) * u
        near = f"{lo:,} or {hi:,}" if lo else f"{hi:,}"
        raise ValueError(f"--transitions {t:,} is not a multiple of {u:,} ({unit_text}), and a run trains exactly "
                         f"the transitions asked for; ask for {near}")
    return t


def whole_units(nominal: int, unit: int) -> int:
    """The multiple of `unit` nearest to `nominal` (at least one unit): a default budget in whole units."""
    return max(1, round(int(nominal) / int(unit))) * int(unit)


def command_line(method: str, flags: Sequence[tuple[str, object]]) -> str:
    """``crowdzoo train METHOD --flag value ...`` (values shell-quoted; a value None writes the bare flag)."""
    parts = ["crowdzoo", "train", method]
    for flag, value in flags:
        parts.append(flag)
        if value is not None:
            parts.append(shlex.quote(value if isinstance(value, str) else f"{value:g}" if isinstance(value, float)
                                     else str(value)))
    return " ".join(parts)


def command_from_args(method: str, args, transitions: int) -> str:
    """The ``crowdzoo train METHOD ...`` line of the flags every trainer shares (dataset, setting, transitions, seed,
    and num-envs, eval-episodes, data-dir where given) in command-line arguments `args`."""
    flags: list[tuple[str, object]] = [("--dataset", args.dataset), ("--setting", args.setting),
                                       ("--transitions", transitions), ("--seed", int(common.arg(args, "seed", 0)))]
    for flag, name in (("--num-envs", "num_envs"), ("--eval-episodes", "eval_episodes")):
        if getattr(args, name, None) is not None:
            flags.append((flag, int(getattr(args, name))))
    if getattr(args, "data_dir", None) is not None:
        flags.append(("--data-dir", str(args.data_dir)))
    return command_line(method, flags)


def check_kinematic(args, method: str) -> None:
    """ValueError unless `args` asks for the kinematic world (training runs there only)."""
    if getattr(args, "backend", "kinematic") not in (None, "kinematic"):
        raise ValueError(f"{method} trains in the kinematic world only (--backend kinematic)")


# ---------------------------------------------------------------------------------------------------- the run


class _PreservedRandomness:
    """Restores Python's, NumPy's and torch's global generators on exit (curve points leave training unchanged)."""

    def __enter__(self):
        import torch

        self._states = (random.getstate(), np.random.get_state(), torch.random.get_rng_state())
        return self

    def __exit__(self, *exc):
        import torch

        py, npy, th = self._states
        random.setstate(py)
        np.random.set_state(npy)
        torch.random.set_rng_state(th)
        return False


class TrainRun:
    """One training run's scaffold (module docstring): seeding, episodes, curve, TensorBoard, kept point,
    run folder, model card.

    Args:
        method: "hicrowd", "sarl" or "crowdattn" (the checkpoint kind and the folder under runs/).
        dataset, setting: what it trains on ("synthetic"/"eth_ucy", "online"/"offline").
        transitions: the budget, a multiple of `unit` (`check_budget`).
        unit, unit_text: transitions collected at once, and how (for the budget's error message).
        seed: seeds Python, NumPy and torch here.
        eval_episodes: the curve's episodes, evenly spaced in the val split (`common.evenly_spaced`).
        eval_points: curve points after the start (every transitions / eval_points, and at the end).
        command: the ``crowdzoo train ...`` line that reproduces the run (the model card shows it).
        label: the progress bar's and the card's name of the run (e.g. "HiCrowd SAC").
        out: the run folder (`run_folder`; default under runs/).
        data_dir: the ETH-UCY folder (else $CROWDZOO_DATA).
        config: constants of the world the val episodes run in.
        backend: the world the val episodes run in (the one training runs in).
        quiet: no progress bar.
        episodes: the training episodes (default `get_episodes(dataset, "train", ...)`, all of them; tests pass
            small sets).
        val_episodes: the episodes the curve's are picked from (default `get_episodes(dataset, "val", ...)`).
        options: the trainer's settings, recorded in train.json.

    Attributes: out (the run folder), train (the training episodes), val (the curve's episodes), writer
    (TensorBoard), points (the curve).
    """

    def __init__(self, method: str, *, dataset: str, setting: str, transitions: int, unit: int, unit_text: str,
                 seed: int, eval_episodes: int, command: str, label: str, eval_points: int = 10,
                 out: str | Path | None = None, data_dir=None, config: Config = DEFAULT, quiet: bool = False,
                 episodes: Sequence | None = None, val_episodes: Sequence | None = None,
                 options: dict | None = None, backend: str = "kinematic", torch_threads: int = 1):
        from crowdzoo.humans import SETTINGS

        if setting not in SETTINGS:
            raise ValueError(f"unknown setting {setting!r}; valid settings are {sorted(SETTINGS)}")
        if int(eval_points) < 1 or int(eval_episodes) < 1:
            raise ValueError("eval_episodes and eval_points must be ≥ 1")
        self.method, self.dataset, self.setting, self.label = method, dataset, setting, label
        self.transitions = check_budget(transitions, unit, unit_text)
        self.unit, self.unit_text = int(unit), unit_text
        self.seed, self.command, self.config, self.backend = int(seed), command, config, backend
        self.human_policy = SETTINGS[setting]
        self.options = dict(options or {})
        from crowdzoo.scenarios import get_episodes

        if val_episodes is None:
            val_episodes = get_episodes(dataset, "val", data_dir=data_dir, config=config)
        if int(eval_episodes) > len(val_episodes):
            raise ValueError(f"--eval-episodes {int(eval_episodes)}: the {dataset} val split has only "
                             f"{len(val_episodes)} episodes")
        self.val = common.evenly_spaced(val_episodes, int(eval_episodes))
        self.val_split_episodes = len(val_episodes)
        self.train = (get_episodes(dataset, "train", data_dir=data_dir, config=config) if episodes is None
                      else episodes)
        self.out = run_folder(method, dataset, setting, out)
        common.torch_threads(torch_threads)
        common.seed_everything(self.seed)
        self.out.mkdir(parents=True, exist_ok=True)
        self.writer = common.tensorboard_writer(self.out / "tb")
        self.bar = common.progress_bar(self.transitions, f"{label} {dataset}/{setting}", disable=quiet)
        self.points: list[dict] = []
        self.every = max(1, math.ceil(self.transitions / int(eval_points)))
        self._next = 0
        self._best: int | None = None
        self._best_state: dict | None = None
        self.train_episodes = 0
        self.eval_time = 0.0
        self.t0 = time.perf_counter()
        self.summary: dict | None = None

    # ------------------------------------------------------------------ during training

    def advance(self, transitions: int) -> None:
        """Training has collected `transitions` of the budget (moves the progress bar)."""
        self.bar.update(max(0, min(int(transitions), self.transitions) - self.bar.n))

    def due(self, transitions: int) -> bool:
        """Whether a curve point is due at `transitions` (the final one comes from `finish`)."""
        return self._next <= transitions < self.transitions

    def point(self, transitions: int, policy: Callable[[], object], *, gradient_steps: int,
              state: Callable[[], dict]) -> dict:
        """Evaluate the deployable policy `policy()` (built from the current weights) on the val episodes
        and record the curve point at `transitions`; `gradient_steps` is how many gradient steps have changed those
        weights, `state()` their checkpoint state, taken when the point is the best so far (`SELECTION`)."""
        from crowdzoo.eval.runner import evaluate

        t = time.perf_counter()
        with _PreservedRandomness():  # building a network draws from torch's generator; training must not see it
            result = evaluate(policy(), self.val, human_policy=self.human_policy, backend=self.backend,
                              config=self.config, num_envs=len(self.val), progress=False)
            took = time.perf_counter() - t
            self.eval_time += took
            p = {"transitions": int(transitions), "gradient_steps": int(gradient_steps),
                 **{k: float(result.metrics[k]) for k in CURVE_METRICS}, "episodes": len(self.val),
                 "wall_time_s": round(time.perf_counter() - self.t0, 2), "eval_time_s": round(took, 2)}
            self.points.append(p)
            if p["gradient_steps"] > 0 and (self._best is None
                                            or selection_key(p) >= selection_key(self.points[self._best])):
                self._best, self._best_state = len(self.points) - 1, state()
        for k in CURVE_METRICS:
            if math.isfinite(p[k]):
                self.writer.add_scalar(f"val/{k}", p[k], p["transitions"])
        self.bar.set_postfix_str(f"val SR {p['SR']:.2f}", refresh=False)
        while self._next <= transitions:
            self._next += self.every
        return p

    def episode(self, transitions: int, *, success: bool, collision: bool, ret: float | None = None,
                length: int | None = None) -> None:
        """A training episode ended at `transitions`: TensorBoard ``train/*`` and the episode count."""
        self.train_episodes += 1
        self.writer.add_scalar("train/success", float(success), transitions)
        self.writer.add_scalar("train/collision", float(collision), transitions)
        if ret is not None:
            self.writer.add_scalar("train/episode_return", float(ret), transitions)
        if length is not None:
            self.writer.add_scalar("train/episode_length", float(length), transitions)

    # ------------------------------------------------------------------ the end

    def finish(self, last_state: dict, *, kind: str, meta: dict, rows: Sequence[tuple[str, str]] = (),
               final: tuple[Callable[[], object], int] | None = None, notes: Sequence[str] = ()) -> dict:
        """Write the run: the final curve point (from ``final = (policy, gradient_steps)`` unless one was
        recorded at the budget), ``policy.pt`` (the kept point's state), ``policy_last.pt`` (`last_state`), the
        curve, train.json and the model card. `meta` is the method's checkpoint metadata (what its policy class
        reads), `rows` its lines of the card's table, `notes` extra card paragraphs. Returns the summary
        (train.json's content)."""
        from crowdzoo import __version__
        from crowdzoo.checkpoint import save_checkpoint
        from crowdzoo.train.card import curve_figure, model_card

        if (not self.points or self.points[-1]["transitions"] != self.transitions) and final is not None:
            make_policy, steps = final
            self.point(self.transitions, make_policy, gradient_steps=steps, state=lambda: last_state)
        self.advance(self.transitions)
        self.bar.close()
        chosen = select(self.points)
        assert self._best == chosen.index  # the incremental choice is the rule's
        wall = time.perf_counter() - self.t0
        common_meta = {
            "method": self.method, "dataset": self.dataset, "setting": self.setting, "seed": self.seed,
            "transitions": self.transitions, "val_episodes": len(self.val),
            "selection": SELECTION, "selected_at": chosen.point["transitions"], "selected": chosen.point,
            "command": self.command, "wall_time_s": round(wall, 1), "crowdzoo_version": __version__,
        }
        policy = save_checkpoint(self.out / "policy.pt", self._best_state, {**meta, **common_meta}, kind=kind)
        save_checkpoint(self.out / "policy_last.pt", last_state,
                        {**meta, **common_meta, "selected_at": self.points[-1]["transitions"],
                         "selected": self.points[-1], "selection": "the final weights"}, kind=kind)
        self._write_curve(chosen)
        summary = self._summary("done", wall, chosen)
        summary["card_rows"] = [list(r) for r in rows]
        summary["card_notes"] = list(notes)
        summary["checkpoint"] = str(policy)
        self._write_json(summary)
        (self.out / "policy.md").write_text(model_card(summary, self._curve_dict(chosen)))
        try:
            curve_figure(self.points, chosen.index, self.out / "curve.png", title=self._title())
        except Exception as exc:  # a figure is a convenience: never lose a trained run over it
            summary["figure_error"] = f"{type(exc).__name__}: {exc}"
            self._write_json(summary)
        self.writer.close()
        self.summary = summary
        return summary

    def _title(self) -> str:
        return f"{self.label}, {self.dataset} {self.setting}: {len(self.val)} validation episodes"

    def _curve_dict(self, chosen: Selection | None) -> dict:
        out = {"label": self.label, "selection": SELECTION,
               "selected_at": None if chosen is None else chosen.point["transitions"],
               "transitions": [p["transitions"] for p in self.points],
               "gradient_steps": [p["gradient_steps"] for p in self.points]}
        out.update({k: [p[k] for p in self.points] for k in CURVE_METRICS})
        out["points"] = self.points
        return out

    def _write_curve(self, chosen: Selection | None) -> None:
        (self.out / "curve.json").write_text(json.dumps(self._curve_dict(chosen), indent=1, allow_nan=True))

    def _summary(self, status: str, wall: float, chosen: Selection | None) -> dict:
        return {
            "method": self.method, "label": self.label, "status": status, "command": self.command,
            "dataset": self.dataset, "setting": self.setting, "seed": self.seed, "transitions": self.transitions,
            "collection_unit": f"{self.unit} ({self.unit_text})",
            "val": {"episodes": len(self.val), "of": self.val_split_episodes},
            "train_split_episodes": len(self.train),
            "options": self.options,
            "selection": SELECTION,
            "selected_at": None if chosen is None else chosen.point["transitions"],
            "selected": None if chosen is None else chosen.point,
            "warning": None if chosen is None else chosen.warning,
            "final": self.points[-1] if self.points else None,
            "start": self.points[0] if self.points else None,
            "wall_time_s": round(wall, 1), "eval_time_s": round(self.eval_time, 1),
            "transitions_per_s": self.transitions / max(wall - self.eval_time, 1e-9) if status == "done" else None,
            "train_episodes": self.train_episodes,
            "run": str(self.out),
        }

    def _write_json(self, summary: dict) -> None:
        (self.out / "train.json").write_text(json.dumps(summary, indent=1, default=str, allow_nan=True))

    @classmethod
    def from_args(cls, method: str, args, *, default_transitions: int, unit: int, unit_text: str,
                  default_eval_episodes: int, **kwargs) -> "TrainRun":
        """A run of ``crowdzoo train METHOD`` arguments `args` (dataset, setting, transitions, seed, eval-episodes,
        out, data-dir, quiet): the budget defaults to `default_transitions` rounded to whole `unit`s, and the
        recorded command is `command_from_args`. `kwargs` go to the constructor (label, options, config, ...)."""
        transitions = (whole_units(default_transitions, unit) if getattr(args, "transitions", None) is None
                       else int(args.transitions))
        return cls(method, dataset=args.dataset, setting=args.setting, transitions=transitions, unit=unit,
                   unit_text=unit_text, seed=int(common.arg(args, "seed", 0)),
                   eval_episodes=int(common.arg(args, "eval_episodes", default_eval_episodes)),
                   out=getattr(args, "out", None), data_dir=getattr(args, "data_dir", None),
                   quiet=bool(getattr(args, "quiet", False)),
                   command=command_from_args(method, args, transitions), **kwargs)

    def __enter__(self) -> "TrainRun":
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc is not None and self.summary is None:  # leave a readable run folder, then re-raise
            try:
                self.bar.close()
                self._write_curve(None)
                summary = self._summary(f"failed: {exc_type.__name__}: {exc}", time.perf_counter() - self.t0, None)
                summary["traceback"] = traceback.format_exception(exc_type, exc, tb)[-6:]
                self._write_json(summary)
                self.writer.close()
            except Exception:  # pragma: no cover - the original error matters more
                pass
        return False


def report(summary: dict) -> None:
    """What ``crowdzoo train`` prints at the end: where it wrote, which point it kept, and the warning."""
    import sys

    sel = summary["selected"]
    print(f"{summary['label']} {summary['dataset']}/{summary['setting']}: {summary['transitions']:,} transitions in "
          f"{summary['wall_time_s']:.0f} s ({summary['eval_time_s']:.0f} s of it validation); final "
          f"point {describe(summary['final'])}")
    print(f"policy.pt keeps the point {describe(sel)} ({sel['gradient_steps']:,} gradient steps): best val "
          "SR, ties by lower NT, latest wins")
    if summary.get("warning"):
        print(f"warning: {summary['warning']}", file=sys.stderr)
    print(f"wrote {summary['run']}/ (policy.pt, policy_last.pt, policy.md, curve.json, curve.png, train.json, tb/)")
