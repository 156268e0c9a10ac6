"""Write every results table from the JSON files `crowdzoo eval --json` wrote into docs/results/.

    python docs/tables.py            # rewrite the tables in docs/results.md and README.md
    python docs/tables.py --check    # exit 1 if either file would change (CI)
    python docs/tables.py --print    # print the generated blocks, change nothing

Only the text between markers is rewritten: in README.md between ``<!-- tables:start -->`` and
``<!-- tables:end -->`` (the headline table of each dataset × setting), in docs/results.md between
``<!-- tables:NAME:start -->`` and ``<!-- tables:NAME:end -->`` for every block NAME of `results_blocks`
(the full table of each setting, the MuJoCo and acceleration-limited runs, the validation split, the offline
ceiling). The prose around them is written by hand.

Which files are read:

* ``docs/results/*.json``: test-split runs. One row per file; the kinematic backend with the paper's robot goes
  into the setting's table, every other backend or robot into the "backends" block, beside the kinematic row of
  the same method. ``reachability_*.json`` feed the ceiling block.
* ``docs/results/val/*.json``: validation-split runs (`docs/select_on_val.py`), ranked per setting.

The runs on the map scenarios (corridor, doorway, junction, room) go into docs/maps.md, between
``<!-- tables:maps:start -->`` and ``<!-- tables:maps:end -->``.

A row is named by what the file records, not by its file name: the policy; for an MPC, where it aims and its cost
(the preset name of `crowdzoo.policies.base.POLICIES` when one matches); for HiCrowd, its checkpoint:
``policies/hicrowd/<dataset>_<setting>.pt`` is the recommended one, ``ablations/<d>_<s>_sac_goal_paper.pt`` the
paper's recipe, any other file its options' name. A file that records a checkpoint's sha256 is matched to the
shipped file with that hash, so results written before a checkpoint was renamed still name it correctly.

Numbers: the metrics are computed from each file's per-episode records (`crowdzoo.eval.metrics.aggregate`), so every
table uses the current definitions (PL, for one, is over successful episodes since 3e2a6f8; files written before
still hold the older PL). The intervals are the file's own ``ci95`` when its ``metrics`` equal those, else they are
recomputed from the records (`crowdzoo.eval.stats.confidence_intervals`, the function ``crowdzoo eval`` uses). The
README's cells give each interval to one digit fewer than the value (FF keeps its three).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

from crowdzoo.eval.metrics import METRICS, EpisodeRecord, aggregate, format_table
from crowdzoo.eval.stats import confidence_intervals

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "docs" / "results"
SETTINGS = [(d, s) for d in ("synthetic", "eth_ucy") for s in ("online", "offline")]
DATASET_NAMES = {"synthetic": "synthetic", "eth_ucy": "ETH-UCY", "corridor": "corridor", "doorway": "doorway",
                 "junction": "junction", "room": "room"}
MAP_SETTINGS = [(d, s) for d in ("corridor", "doorway", "junction", "room") for s in ("online", "offline")]
"""The map scenarios (`crowdzoo.scenarios.maps`), in docs/maps.md's table."""

PAPER_HICROWD = {("eth_ucy", "online"): (1.00, 19.10, 0.001), ("synthetic", "online"): (1.00, 30.88, 0.000),
                 ("eth_ucy", "offline"): (0.88, 21.82, 0.001), ("synthetic", "offline"): (0.99, 35.21, 0.000)}
"""HiCrowd's own results in its paper (SR, NT, FF) on its episodes, for reference; the other columns are not given."""
PAPER_ROW = "HiCrowd, the paper's own result (its episodes)"

BASELINES = {"straight": "Straight (floor)", "orca": "ORCA", "sarl": "SARL", "crowdattn": "CrowdAttn"}
HEADLINE_SOCIAL = ("SPL", "personal_space_time", "ped_extra_time")
"""Social metrics the README's tables add when a file has them (ped_extra_time: online runs only)."""
SOCIAL_GROUPS = {
    "navigation and motion": ("SPL", "time_stalled", "failure_to_progress", "accel_mean", "accel_max",
                              "ang_accel_mean", "ang_accel_max", "jerk", "jerk_max", "path_irregularity"),
    "proximity and groups": ("intimate_space_time", "personal_space_time", "min_ttc", "mean_min_distance",
                             "group_intrusions", "group_intrusion_time"),
    "pedestrian impact": ("ped_extra_path", "ped_extra_time", "ped_speed_loss", "ped_yielded"),
}
"""How docs/results.md splits the social metrics (`crowdzoo.eval.social.SOCIAL_METRICS`) into tables."""


# ------------------------------------------------------------------------------------------------ the rows


@dataclass
class Row:
    """One evaluation file: what ran, where, and its numbers."""

    path: Path
    dataset: str
    setting: str
    split: str
    backend: str
    robot: str
    episodes: int
    kind: str
    """"baseline", "mpc", "hicrowd" or "other"."""
    name: str
    """The policy name, the MPC preset name, or for HiCrowd "recommended", "paper" or the checkpoint's options."""
    label: str
    metrics: dict
    ci: dict = field(default_factory=dict)
    own_intervals: bool = False
    """Whether the intervals are the file's own ``ci95`` or were recomputed here."""


def _sha256_index() -> dict[str, str]:
    """sha256 -> repo-relative path of every shipped checkpoint."""
    out = {}
    for p in sorted((REPO / "policies").rglob("*.pt")):
        out[hashlib.sha256(p.read_bytes()).hexdigest()] = p.relative_to(REPO).as_posix()
    return out


def _mpc_name(policy: str, data: dict) -> tuple[str, str, str]:
    """(name, follow, cost) of an MPC run: the preset whose follow point and cost the file records."""
    from crowdzoo.policies.base import POLICIES

    preset = POLICIES.get(policy, (None, {}))[1]
    follow = data.get("follow") or preset.get("follow", "goal")
    recorded = data.get("mpc_cost")
    cost = (recorded.get("preset") or "custom") if recorded else preset.get("cost", "paper")
    for name, (target, kw) in POLICIES.items():
        if target.endswith(":MPCPolicy") and kw == {"follow": follow, "cost": cost}:
            return name, follow, cost
    return f"mpc ({follow} × {cost})", follow, cost


_RECIPES: dict[str, str] = {}


def _recipe(path: str) -> str:
    """"SAC, plan prior, lookahead cost" from a HiCrowd checkpoint's metadata ("" if it cannot be read)."""
    if path not in _RECIPES:
        try:
            from crowdzoo.checkpoint import load_checkpoint
            from crowdzoo.config import mpc_cost

            _, meta = load_checkpoint(REPO / path, kind="hicrowd")
            cost = mpc_cost(meta.get("mpc_cost") or meta.get("mpc_options")).preset or "custom"
            _RECIPES[path] = f"{meta.get('algo', '?').upper()}, {meta.get('prior', 'goal')} prior, {cost} cost"
        except Exception:  # noqa: BLE001 - a label without its recipe is still a label
            _RECIPES[path] = ""
    return _RECIPES[path]


def _hicrowd_name(checkpoint: str | None, dataset: str, setting: str) -> tuple[str, str]:
    """(name, label) of a HiCrowd run from its checkpoint path."""
    prefix = f"{dataset}_{setting}"
    if checkpoint in (None, f"policies/hicrowd/{prefix}.pt"):
        recipe = _recipe(f"policies/hicrowd/{prefix}.pt")
        return "recommended", "HiCrowd, recommended" + (f" ({recipe})" if recipe else "")
    stem = Path(checkpoint).stem
    options = stem[len(prefix) + 1:] if stem.startswith(prefix + "_") else stem
    if options == "sac_goal_paper":
        return "paper", "HiCrowd, the paper's recipe (SAC, goal prior, paper cost)"
    if re.fullmatch(r"seed\d+", options):
        return options, f"HiCrowd, recommended recipe, seed {options[4:]} (not shipped)"
    shipped = (REPO / checkpoint).is_file()
    return options, f"HiCrowd `{options}`" + ("" if shipped else f" (`{checkpoint}`, not shipped)")


def _records(data: dict) -> list[EpisodeRecord]:
    out = []
    for r in data["records"]:
        r = dict(r)
        if r.get("min_distance") is None:
            r["min_distance"] = math.inf
        out.append(EpisodeRecord(**{k: r.get(k) for k in EpisodeRecord.__dataclass_fields__ if k in r}))
    return out


def _same(a, b) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return (not math.isfinite(a) and not math.isfinite(b)) or abs(a - b) <= 1e-9 * max(1.0, abs(b))


def read_row(path: Path, hashes: dict[str, str]) -> Row | None:
    """The row of one `crowdzoo eval --json` file (None for other JSON files)."""
    data = json.loads(path.read_text())
    if "metrics" not in data or "policy" not in data:
        return None
    policy, dataset, setting = data["policy"], data["dataset"], data["setting"]
    checkpoint = hashes.get(data.get("checkpoint_sha256"), data.get("checkpoint"))
    if policy in BASELINES:
        kind, name, label = "baseline", policy, BASELINES[policy]
        default = f"policies/{policy}/{dataset}_{setting}.pt"
        seed = re.fullmatch(rf"policies/{policy}/ablations/{dataset}_{setting}_seed(\d+)\.pt", checkpoint or "")
        if seed:
            name, label = f"{policy}-seed{seed[1]}", f"{label}, seed {seed[1]} (not shipped)"
        elif checkpoint not in (None, default):
            label += f" (`{checkpoint}`)"
    elif policy.startswith("mpc"):
        kind = "mpc"
        name, follow, cost = _mpc_name(policy, data)
        label = f"`{name}` ({follow} × {cost})"
    elif policy == "hicrowd":
        kind = "hicrowd"
        name, label = _hicrowd_name(checkpoint, dataset, setting)
    else:
        kind, name, label = "other", policy, f"`{policy}`"
    records = _records(data)
    metrics = aggregate(records)
    own = "ci95" in data and all(_same(data["metrics"].get(k), v) for k, v in metrics.items())
    ci = data["ci95"] if own else confidence_intervals(records)
    return Row(path=path, dataset=dataset, setting=setting, split=data.get("split", "test"),
               backend=data.get("backend", "kinematic"), robot=data.get("robot") or "paper",
               episodes=int(data["episodes"]), kind=kind, name=name, label=label, metrics=metrics, ci=ci,
               own_intervals=own)


def read_rows(folder: Path, hashes: dict[str, str]) -> list[Row]:
    rows = [read_row(p, hashes) for p in sorted(folder.glob("*.json"))]
    return [r for r in rows if r is not None]


def _order(row: Row) -> tuple:
    from crowdzoo.policies.base import POLICIES

    mpcs = [n for n, (t, _) in POLICIES.items() if t.endswith(":MPCPolicy")]
    if row.kind == "baseline":  # a seed row ("sarl-seed1") right after its method's shipped row
        method = row.name.split("-seed")[0]
        return (0, list(BASELINES).index(method), "" if method == row.name else row.name)
    if row.kind == "mpc":
        return (1, mpcs.index(row.name) if row.name in mpcs else len(mpcs), row.name)
    if row.kind == "hicrowd":
        return (2, {"recommended": 0, "paper": 1}.get(row.name, 2), row.name)
    return (3, 0, row.name)


def _unique(rows: list[Row]) -> dict[str, Row]:
    """{label: row} in table order; of two files with the same label, the one with its own intervals (newer) wins."""
    out: dict[str, Row] = {}
    for r in sorted(rows, key=_order):
        if r.label not in out or (r.own_intervals and r.episodes >= out[r.label].episodes):
            out[r.label] = r
    return out


# ------------------------------------------------------------------------------------------------ formatting


def _digits(key: str) -> int:
    if key in ("CR_human", "CR_obstacle"):
        return 3
    if key in METRICS:
        return 2 if key in ("NT", "PL", "MP") else 3
    from crowdzoo.eval.social import SOCIAL_METRICS

    return next((m.digits for m in SOCIAL_METRICS if m.name == key), 2)


def compact_cell(key: str, value, interval) -> str:
    """"0.962 [0.94, 0.98]": the value as the tables print it, the interval to one digit fewer (FF keeps its
    three)."""
    if value is None or not math.isfinite(value):
        return "–"
    d = _digits(key)
    text = _num(value, d)
    if interval is not None and all(v is not None and math.isfinite(v) for v in interval):
        k = d if key == "FF" else max(d - 1, 1)  # FF is mostly below 0.05: two digits would say little
        text += f" [{_num(interval[0], k)}, {_num(interval[1], k)}]"
    return text


def _num(x: float, digits: int) -> str:
    """`x` to `digits` decimals, without a minus sign on a zero ("-0.0")."""
    text = f"{x:.{digits}f}"
    return text[1:] if text.startswith("-") and float(text) == 0 else text


def _header(key: str) -> str:
    """A column's name: HiCrowd's metrics as they are, a social metric with its unit and better direction."""
    if key in METRICS:
        return key
    from crowdzoo.eval.social import metric_label

    return metric_label(key)


def _full_cell(key: str, value, interval) -> str:
    if value is None or not math.isfinite(value):
        return "–"
    d = _digits(key)
    text = _num(value, d)
    if interval is not None and all(v is not None and math.isfinite(v) for v in interval):
        text += f" [{_num(interval[0], d)}, {_num(interval[1], d)}]"
    return text


def _title(dataset: str, setting: str, rows, split: str = "test") -> str:
    """"ETH-UCY, online (500 test episodes)"."""
    counts = sorted({r.episodes for r in rows})
    n = "/".join(str(c) for c in counts) if counts else "?"
    return f"{DATASET_NAMES[dataset]}, {setting} ({n} {split} episodes)"


def _paper_metrics(dataset: str, setting: str) -> dict:
    sr, nt, ff = PAPER_HICROWD[(dataset, setting)]
    return {"SR": sr, "NT": nt, "FF": ff}


def headline_table(rows: list[Row], dataset: str, setting: str) -> str:
    """The README's table of one setting: the baselines, HiCrowd (the paper's recipe and the recommended one),
    `mpc-plan` and the paper's row, with compact intervals."""
    by = {(r.kind, r.name): r for r in _unique(rows).values()}
    picks = [("baseline", "straight"), ("baseline", "orca"), ("mpc", "mpc"), ("baseline", "sarl"),
             ("baseline", "crowdattn"), ("hicrowd", "paper"), ("hicrowd", "recommended"), ("mpc", "mpc-plan")]
    chosen = [(by[p].label, by[p]) for p in picks if p in by]
    social = [m for m in HEADLINE_SOCIAL if any(m in r.metrics for _, r in chosen)]
    columns = ["SR", "CR", "NT", "FF", *social]
    lines = [f"**{_title(dataset, setting, [r for _, r in chosen])}**", "",
             "| Method | " + " | ".join(_header(k) for k in columns) + " |", "|---|" + "---:|" * len(columns)]
    for label, r in chosen:
        lines.append(f"| {label} | " + " | ".join(compact_cell(k, r.metrics.get(k), r.ci.get(k)) for k in columns)
                     + " |")
    paper = _paper_metrics(dataset, setting)
    lines.append(f"| {PAPER_ROW} | " + " | ".join(compact_cell(k, paper.get(k), None) for k in columns) + " |")
    return "\n".join(lines)


def readme_block(rows: list[Row]) -> str:
    parts = []
    for d, s in SETTINGS:
        sel = [r for r in rows if (r.dataset, r.setting, r.backend, r.robot) == (d, s, "kinematic", "paper")]
        if sel:
            parts.append(headline_table(sel, d, s))
    parts.append("95 % intervals in brackets: Wilson for SR and CR, a bootstrap over episodes for the others. The "
                 "paper's row is on its own episodes.")
    summary = seeds_summary(rows)
    if summary:
        parts.append(summary)
    return "\n\n".join(parts)


def _social_tables(rows: dict[str, Row]) -> list[str]:
    out = []
    for group, names in SOCIAL_GROUPS.items():
        cols = [m for m in names if any(m in r.metrics for r in rows.values())]
        if not cols:
            continue
        lines = [f"*Social-navigation metrics: {group}* (`crowdzoo.eval.social`)", "",
                 "| Method | " + " | ".join(_header(m) for m in cols) + " |", "|---|" + "---:|" * len(cols)]
        for label, r in rows.items():
            if any(m in r.metrics for m in cols):
                lines.append(f"| {label} | " + " | ".join(_full_cell(m, r.metrics.get(m), r.ci.get(m))
                                                         for m in cols) + " |")
        out.append("\n".join(lines))
    return out


def setting_block(rows: list[Row], dataset: str, setting: str) -> str:
    """docs/results.md's full table of one setting: every kinematic, paper-robot test run, with intervals."""
    uniq = _unique(rows)
    table = {label: r.metrics for label, r in uniq.items()}
    intervals = {label: r.ci for label, r in uniq.items()}
    table[PAPER_ROW] = _paper_metrics(dataset, setting)
    text = format_table(table, _title(dataset, setting, uniq.values()),
                        intervals=intervals)
    return "\n\n".join([text, *_social_tables(uniq)])


def backends_block(test_rows: list[Row]) -> str:
    """The runs on another backend or robot, each beside the kinematic, paper-robot run of the same method."""
    other = [r for r in test_rows if (r.backend, r.robot) != ("kinematic", "paper")]
    if not other:
        return "No MuJoCo or acceleration-limited results yet."
    parts = []
    cols = ["SR", "CR", "TR", "NT", "FF"]
    for d, s in SETTINGS:
        here = [r for r in other if (r.dataset, r.setting) == (d, s)]
        if not here:
            continue
        labels = sorted({r.label for r in here}, key=lambda lab: _order(next(r for r in here if r.label == lab)))
        base = {r.label: r for r in test_rows
                if (r.dataset, r.setting, r.backend, r.robot) == (d, s, "kinematic", "paper")}
        lines = [f"**{_title(d, s, here)}**", "", "| Method | robot | backend | " + " | ".join(cols) + " |",
                 "|---|---|---|" + "---:|" * len(cols)]
        for label in labels:
            runs = [r for r in here if r.label == label] + ([base[label]] if label in base else [])
            for r in sorted(runs, key=lambda r: (r.robot != "paper", r.backend != "kinematic")):
                backend = "MuJoCo" if r.backend == "mujoco" else r.backend
                lines.append(f"| {label} | {r.robot} | {backend} | "
                             + " | ".join(_full_cell(k, r.metrics.get(k), r.ci.get(k)) for k in cols) + " |")
        parts.append("\n".join(lines))
    return "\n\n".join(parts)


def val_block(val_rows: list[Row]) -> str:
    """Every validation run of each setting, best first (SR, then the lower NT)."""
    if not val_rows:
        return "No validation results yet (`python docs/select_on_val.py`)."
    parts = []
    for d, s in SETTINGS:
        here = [r for r in val_rows if (r.dataset, r.setting, r.backend, r.robot) == (d, s, "kinematic", "paper")]
        if not here:
            continue
        uniq = sorted(_unique(here).values(),
                      key=lambda r: (-r.metrics["SR"], r.metrics["NT"] if math.isfinite(r.metrics["NT"]) else 1e9))
        table = {r.label: r.metrics for r in uniq}
        parts.append(format_table(table, _title(d, s, uniq, "val"),
                                  intervals={r.label: r.ci for r in uniq}))
    return "\n\n".join(parts)


SEED_METHODS = {"hicrowd": "HiCrowd recommended", "sarl": "SARL", "crowdattn": "CrowdAttn"}
"""The learned methods trained with several seeds: the shipped checkpoint is the best of them on val."""


def _shipped_name(method: str) -> str:
    return "recommended" if method == "hicrowd" else method


def _seed_of(row: Row, method: str = "hicrowd") -> int | None:
    """The training seed of a row of `method`: "seedK" rows by name (HiCrowd "seedK", a baseline "sarl-seedK"),
    the shipped checkpoint from its metadata."""
    prefix = "seed" if method == "hicrowd" else f"{method}-seed"
    if row.name.startswith(prefix):
        return int(row.name[len(prefix):])
    if row.name == _shipped_name(method):
        try:
            from crowdzoo.checkpoint import load_checkpoint

            _, meta = load_checkpoint(REPO / f"policies/{method}/{row.dataset}_{row.setting}.pt", kind=method)
            return int(meta["seed"])
        except Exception:  # noqa: BLE001 - a checkpoint without a recorded seed has no seed row
            return None
    return None


def seed_rows(rows: list[Row], dataset: str, setting: str, method: str = "hicrowd") -> dict[int, Row]:
    """{seed: row} of one learned method's seeds in one setting (kinematic, paper robot; for HiCrowd its
    recommended recipe), the shipped one included; empty where the shipped checkpoint has no sibling seeds."""
    kind = "hicrowd" if method == "hicrowd" else "baseline"
    prefix = "seed" if method == "hicrowd" else f"{method}-seed"
    here = [r for r in rows if (r.dataset, r.setting, r.backend, r.robot) == (dataset, setting, "kinematic", "paper")
            and r.kind == kind and (r.name == _shipped_name(method) or r.name.startswith(prefix))]
    out = {}
    for r in here:
        k = _seed_of(r, method)
        if k is not None:
            out[k] = r
    return dict(sorted(out.items())) if len(out) > 1 else {}


def seeds_summary(test_rows: list[Row]) -> str:
    """One sentence per learned method: its test SR over its seeds in every setting that has them."""
    sentences = []
    for method, title in SEED_METHODS.items():
        parts = []
        for d, s in SETTINGS:  # the README's datasets; the map seeds are in docs/results.md's seed table
            seeds = seed_rows(test_rows, d, s, method)
            if seeds:
                sr = [r.metrics["SR"] for r in seeds.values()]
                parts.append(f"{DATASET_NAMES[d]} {s} {sum(sr) / len(sr):.3f} ({min(sr):.3f}–{max(sr):.3f}, "
                             f"{len(sr)} seeds)")
        if parts:
            sentences.append(f"{title}: " + "; ".join(parts) + ".")
    if not sentences:
        return ""
    return ("Test SR over the training seeds (mean, min–max; the shipped seed is the best on val). "
            + " ".join(sentences))


def seeds_block(test_rows: list[Row], val_rows: list[Row]) -> str:
    """Each learned method's seeds side by side: val (where the shipped one was chosen) and test."""
    lines = ["| method | setting | seed | val SR | val NT | test SR | test NT | test FF |",
             "|---|---|---:|---:|---:|---:|---:|---:|"]
    found = False
    for method, title in SEED_METHODS.items():
        for d, s in SETTINGS + MAP_SETTINGS:
            test, val = seed_rows(test_rows, d, s, method), seed_rows(val_rows, d, s, method)
            for k, r in test.items():
                found = True
                v = val.get(k)
                mark = " (shipped)" if r.name == _shipped_name(method) else ""
                lines.append(f"| {title} | {DATASET_NAMES[d]} {s} | {k}{mark} | "
                             + (f"{_num(v.metrics['SR'], 3)} | {_num(v.metrics['NT'], 2)}" if v else "– | –")
                             + " | " + " | ".join(_full_cell(m, r.metrics.get(m), r.ci.get(m))
                                                  for m in ("SR", "NT", "FF")) + " |")
            if test:
                sr = [r.metrics["SR"] for r in test.values()]
                mean = sum(sr) / len(sr)
                sd = math.sqrt(sum((x - mean) ** 2 for x in sr) / max(len(sr) - 1, 1))
                lines.append(f"| {title} | {DATASET_NAMES[d]} {s} | mean ± sd | | | {mean:.3f} ± {sd:.3f} | | |")
    return "\n".join(lines) if found else "No learned method has more than one seed yet."


def reachability_block(folder: Path) -> str:
    lines = ["| dataset | split | episodes | grid (m) | solvable by any robot with v ≤ v_max |", "|---|---|---:|---:|---:|"]
    found = False
    for p in sorted(folder.glob("reachability_*.json")):
        d = json.loads(p.read_text())
        found = True
        kind = "upper bound" if d.get("bound") else "estimate"
        lines.append(f"| {DATASET_NAMES.get(d['dataset'], d['dataset'])} | {d['split']} | {d['episodes']} | "
                     f"{d['resolution']:g} | {d['solvable']:.3f} ({kind}) |")
    return "\n".join(lines) if found else "No reachability results yet (`crowdzoo data reachability --json`)."


def maps_block(test_rows: list[Row]) -> str:
    """docs/maps.md's table: every method run on each map scenario × setting, collisions split by cause."""
    cols = ["SR", "CR_human", "CR_obstacle", "TR", "NT", "FF"]
    parts = []
    for d, s in MAP_SETTINGS:
        here = [r for r in test_rows if (r.dataset, r.setting, r.backend, r.robot) == (d, s, "kinematic", "paper")]
        if not here:
            continue
        uniq = _unique(here)
        lines = [f"**{_title(d, s, uniq.values())}**", "", "| Method | " + " | ".join(cols) + " |",
                 "|---|" + "---:|" * len(cols)]
        for label, r in uniq.items():
            lines.append(f"| {label} | " + " | ".join(compact_cell(k, r.metrics.get(k), r.ci.get(k)) for k in cols)
                         + " |")
        parts.append("\n".join(lines))
    if not parts:
        return "No map results yet."
    return "\n\n".join(parts + ["95 % intervals in brackets (Wilson for SR and TR, a bootstrap for NT and FF); "
                                  "CR_human + CR_obstacle = CR."])


def results_blocks(test_rows: list[Row], val_rows: list[Row], folder: Path) -> dict[str, str]:
    """NAME -> generated text of every block of docs/results.md."""
    blocks = {}
    for d, s in SETTINGS:
        sel = [r for r in test_rows if (r.dataset, r.setting, r.backend, r.robot) == (d, s, "kinematic", "paper")]
        blocks[f"{d}_{s}"] = setting_block(sel, d, s) if sel else f"No results for {d} {s} yet."
    blocks["backends"] = backends_block(test_rows)
    blocks["val"] = val_block(val_rows)
    blocks["reachability"] = reachability_block(folder)
    blocks["seeds"] = seeds_block(test_rows, val_rows)
    return blocks


# ------------------------------------------------------------------------------------------------ the files


def replace_between(text: str, start: str, end: str, body: str, where: str) -> str:
    i, j = text.find(start), text.find(end)
    if i < 0 or j < i:
        raise SystemExit(f"{where}: markers {start} ... {end} not found; add them where the tables go")
    return text[: i + len(start)] + "\n" + body.strip("\n") + "\n" + text[j:]


def render(results: Path = RESULTS, readme: Path = REPO / "README.md",
           doc: Path = REPO / "docs" / "results.md") -> dict[Path, str]:
    """{file: its new text} for README.md and docs/results.md."""
    hashes = _sha256_index()
    test_rows = read_rows(results, hashes)
    val_rows = read_rows(results / "val", hashes) if (results / "val").is_dir() else []
    out = {}
    text = readme.read_text()
    out[readme] = replace_between(text, "<!-- tables:start -->", "<!-- tables:end -->", readme_block(test_rows),
                                  readme.name)
    text = doc.read_text()
    for name, body in results_blocks(test_rows, val_rows, results).items():
        text = replace_between(text, f"<!-- tables:{name}:start -->", f"<!-- tables:{name}:end -->", body,
                               doc.name)
    out[doc] = text
    maps_doc = doc.with_name("maps.md")
    if maps_doc.is_file():
        out[maps_doc] = replace_between(maps_doc.read_text(), "<!-- tables:maps:start -->",
                                        "<!-- tables:maps:end -->", maps_block(test_rows), maps_doc.name)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if README.md or docs/results.md would change")
    ap.add_argument("--print", action="store_true", help="print the generated blocks, write nothing")
    ap.add_argument("--results", type=Path, default=RESULTS, help="folder of the eval JSON files")
    args = ap.parse_args(argv)
    if args.print:
        hashes = _sha256_index()
        test_rows = read_rows(args.results, hashes)
        val_rows = read_rows(args.results / "val", hashes) if (args.results / "val").is_dir() else []
        print(readme_block(test_rows))
        for name, body in results_blocks(test_rows, val_rows, args.results).items():
            print(f"\n<!-- {name} -->\n{body}")
        return 0
    stale = []
    for path, text in render(args.results).items():
        if path.read_text() != text:
            stale.append(path)
            if not args.check:
                path.write_text(text)
    if args.check:
        for path in stale:
            print(f"{path.relative_to(REPO)} is out of date: run python docs/tables.py", file=sys.stderr)
        return 1 if stale else 0
    for path in stale:
        print(f"rewrote the tables in {path.relative_to(REPO)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
