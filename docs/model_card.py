"""Ship a training run: its model card, checkpoint and curve into policies/<method>/ (HiCrowd, SARL, CrowdAttn).

It reads the run folder that ``crowdzoo train hicrowd`` wrote (train.json, curve.json, curve.png, policy.pt) and
the test-set results that ``crowdzoo eval ... --json`` wrote, writes the card (the run's own card,
`crowdzoo.train.card.model_card`, under the shipped name, plus the test-set table) and copies the checkpoint and
the curve next to it::

    python docs/model_card.py --run runs/hicrowd/synthetic_online_20250101-120000 --name synthetic_online_ppo \\
        --eval docs/results/hicrowd-ppo_synthetic_online.json --status "Trained with PPO ..."

``--method sarl`` or ``crowdattn`` ships a baseline's run the same way (``--keep-section "Gaps to the paper"``
carries that section over from the card it replaces). The comparison rows come from ``docs/results/<method>_<dataset>_<setting>.json`` for ``--compare``. Runs written
before the trainer scaffold (no ``command`` in train.json, MPC options under ``mpc_options``) still get a card:
their command is rebuilt from the recorded options, with the cost as ``--cost NAME`` (or the nearest preset plus
field flags). Their curves ran on episodes set aside from the train split, before the val split existed; the
card says so, and the rebuilt command is today's, whose curve runs on validation episodes.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
LABELS = {"hicrowd": "hicrowd (default SAC checkpoint)", "hicrowd-nearest": "hicrowd (SAC, nearest-pedestrian MPC)",
          "hicrowd-anchor": "hicrowd (SAC, nearest-pedestrian MPC, carrot prior + anchor)",
          "hicrowd-margin": "hicrowd (SAC, margin-cost MPC, carrot prior + anchor)",
          "hicrowd-lookahead": "hicrowd (SAC, margin cost + lookahead MPC, carrot prior + anchor)",
          "hicrowd-lookahead-time": "hicrowd (the same, curve on a time-disjoint slice of the train split)",
          "hicrowd-plan": "hicrowd (SAC, margin cost + lookahead MPC, space-time plan prior + anchor)",
          "hicrowd-plan-time": "hicrowd (SAC, lookahead MPC, plan prior + anchor, time-disjoint curve slice)"}


def _which_episodes(n: int, dataset: str, split: str = "test") -> str:
    """"all 500" or, for a run on the first n episodes of the split, "the first 50 of the 500"."""
    from crowdzoo.scenarios import get_episodes

    try:
        total = len(get_episodes(dataset, split))
    except (OSError, ValueError):  # ETH-UCY without its data: the count as recorded
        return f"all {n}"
    return f"all {n}" if n >= total else f"the first {n} of the {total}"


def _row(name: str, m: dict) -> str:
    return (f"| {name} | {m['SR']:.3f} | {m['CR']:.3f} | {m['TR']:.3f} | {m['NT']:.2f} | {m['PL']:.2f} | "
            f"{m['MP']:.2f} | {m['FF']:.3f} |")


def legacy_command(opts: dict, meta: dict) -> str:
    """The ``crowdzoo train hicrowd`` line of a run written before the scaffold, from its options and its
    checkpoint's recorded MPC cost (``mpc_cost`` or the older ``mpc_options``)."""
    from crowdzoo.policies.hicrowd import checkpoint_cost
    from crowdzoo.train.hicrowd import HiCrowdTrainOptions, cost_flags
    from crowdzoo.train.scaffold import command_line

    d = HiCrowdTrainOptions()
    flags = [("--algo", opts["algo"]), ("--dataset", opts["dataset"]), ("--setting", opts["setting"]),
             ("--transitions", int(opts["transitions"])), ("--seed", int(opts["seed"]))]
    if opts.get("eval_episodes", d.eval_episodes) != d.eval_episodes:
        flags.append(("--eval-episodes", int(opts["eval_episodes"])))
    if opts["algo"] == "sac" and opts.get("prior", d.prior) != d.prior:
        flags.append(("--prior", opts["prior"]))
    if opts.get("prior_anchor", d.prior_anchor) != d.prior_anchor:
        flags.append(("--prior-anchor", float(opts["prior_anchor"])))
    flags += cost_flags(checkpoint_cost({**{"mpc_options": opts.get("mpc_options")}, **meta}).to_record())
    return command_line("hicrowd", flags)


def scaffold_command(opts: dict) -> str:
    """Today's ``crowdzoo train hicrowd`` line of a scaffold run's recorded options (train.json ``options``): the
    flags that differ from today's defaults only, so a run of the default recipe reads
    ``crowdzoo train hicrowd --dataset D --setting S [--seed K]`` even when it was started with flags that were
    needed then (``--eval-episodes 100`` before 100 became the default)."""
    from crowdzoo.config import mpc_cost
    from crowdzoo.train.hicrowd import HiCrowdTrainOptions, command_line

    d = HiCrowdTrainOptions()
    raw = HiCrowdTrainOptions(
        algo=opts["algo"], dataset=opts["dataset"], setting=opts["setting"], lambda_follow=opts.get("lambda_follow"),
        transitions=int(opts["transitions"]), seed=int(opts["seed"]),
        num_envs=None if opts.get("num_envs") in (None, 4 if opts["algo"] == "sac" else 16) else int(opts["num_envs"]),
        eval_episodes=int(opts.get("eval_episodes", d.eval_episodes)), recipe=opts.get("recipe", d.recipe),
        prior=opts.get("prior"), prior_anchor=opts.get("prior_anchor"), hold=opts.get("hold"),
        cost=mpc_cost(opts["cost"]) if opts.get("cost") else None, backend=opts.get("backend", d.backend))
    return command_line(raw, raw.resolved())


def _pre_val(dataset: str, k: int, mode: str | None) -> dict:
    """The card's entries (`crowdzoo.train.card.data_row`) of a run from before the val split, whose curve's `k`
    episodes came out of the train split (`mode` "time": from the end of each recording's train range)."""
    from crowdzoo.train.card import DATASET_WORDS

    ds = DATASET_WORDS.get(dataset, dataset)
    if mode == "time":
        how = (f"{k} episodes from the last 20 % of each recording's train range, the training episodes that "
               "overlap them in time left out")
    else:
        how = f"{k} evenly spaced episodes, the others trained on"
    return {"val": None, "curve_episodes": f"{k} episodes set aside from the train split",
            "data": f"the {ds} train split of a run from before the val split: its curve and kept point ran on "
                    f"{how} (never the test set)"}


def _legacy(run: Path, train: dict, curve: dict, meta: dict) -> tuple[dict, dict]:
    """A pre-scaffold run's train.json and curve.json in the scaffold's shape (unknown entries as None)."""
    from crowdzoo.train.hicrowd import card_rows

    opts = train["options"]
    cost = meta.get("mpc_cost", meta.get("mpc_options", opts.get("mpc_options")))
    points = []
    for p in curve["points"]:
        points.append({"transitions": p["transitions"], "gradient_steps": None, "SR": p["success_rate"],
                       "CR": p.get("collision_rate"), "TR": p.get("timeout_rate"), "NT": None, "PL": None})
    chosen = next(p for p in points if p["transitions"] == train["selected_at"])
    summary = {
        "method": "hicrowd", "label": f"HiCrowd {opts['algo'].upper()}", "dataset": opts["dataset"],
        "setting": opts["setting"], "seed": opts["seed"], "transitions": train["transitions"], "run": str(run),
        "command": legacy_command(opts, meta), "selected": chosen, "final": points[-1],
        "selection": "the best success rate on the curve's episodes after the initial point, ties broken by "
                     "return, latest wins ties (the rule of the runs before the trainer scaffold)",
        "collection_unit": f"{opts['num_envs']} envs", "train_episodes": train.get("train_episodes", 0),
        **_pre_val(opts["dataset"], opts["eval_episodes"], opts.get("heldout")),
        "wall_time_s": train["wall_time_s"], "eval_time_s": train.get("eval_time_s", math.nan),
        "card_rows": card_rows({**opts, "cost": cost}),
    }
    return summary, {"points": points}


def card(run: Path, name: str, status: str, eval_json: Path, compare: list[str], title_extra: str = "",
         method: str = "hicrowd", extra: str = "") -> str:
    """The card of `run` shipped as policies/<method>/<name>.pt; `extra` (markdown) is appended."""
    from crowdzoo.checkpoint import load_checkpoint
    from crowdzoo.train.card import DATASET_WORDS, SETTING_WORDS, model_card

    summary = json.loads((run / "train.json").read_text())
    curve = json.loads((run / "curve.json").read_text())
    _, meta = load_checkpoint(run / "policy.pt", kind=method)
    if method != "hicrowd":
        if "val" not in summary:
            raise SystemExit(f"{run}: a {method} run from before the val split; retrain it to ship it")
    elif "command" not in summary:
        summary, curve = _legacy(run, summary, curve, meta)
    elif "val" not in summary:  # a scaffold run from before the val split
        old = summary.get("heldout", {})
        summary = {**summary, **_pre_val(summary["dataset"], old.get("episodes"), old.get("mode"))}
    else:
        summary = {**summary, "command": scaffold_command(summary["options"])}
    ds, st = summary["dataset"], summary["setting"]
    words = DATASET_WORDS.get(ds, ds)
    if method == "hicrowd":
        algo = summary["label"].split()[-1]
        title = f"HiCrowd ({algo}), {words}, {SETTING_WORDS[st]}{title_extra}: `{name}.pt`"
    else:
        title = f"{summary['label']}, {words}, {SETTING_WORDS[st]}{title_extra}: `{name}.pt`"
    env = "CROWDZOO_DATA=/path/to/eth_ucy " if ds == "eth_ucy" else ""
    text = model_card(summary, curve, title=title, status=f"**Status: {status}**", image=f"{Path(name).name}_curve.png",
                      command=f"{env}{summary['command']}")
    ev = json.loads(eval_json.read_text())
    split = ev.get("split", "test")
    folder = REPO / "docs" / "results" / ("val" if split == "val" else "")
    out = f"docs/results/{'val/' if split == 'val' else ''}NAME_{ds}_{st}.json"
    lines = [
        f"Shipped with `python docs/model_card.py{'' if method == 'hicrowd' else ' --method ' + method} --run {run} "
        f"--name {name} --eval {eval_json}`: this card, "
        f"`{name}.pt` (the run's policy.pt) and `{name}_curve.png`/`.json`.",
        "",
        f"## Evaluation ({_which_episodes(ev['episodes'], ds, split)} {words} {split} episodes, {st}, kinematic "
        "backend)",
        "",
        f"`{env}crowdzoo eval --policy NAME --dataset {ds} --setting {st}{' --split val' if split == 'val' else ''} "
        f"--json {out}` "
        f"(this one: `--policy {method} --checkpoint policies/{method}/{name}.pt`)",
        "",
        "| Method | SR | CR | TR | NT | PL | MP | FF |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
        _row(f"{method} (this)", ev["metrics"]),
    ]
    for other in compare:
        path = folder / f"{other}_{ds}_{st}.json"
        if path.is_file() and path.resolve() != eval_json.resolve():
            label = f"{other} (shipped)" if other == method else LABELS.get(other, other)
            lines.append(_row(label, json.loads(path.read_text())["metrics"]))
    return text + "\n" + "\n".join(lines) + "\n" + (f"\n{extra.strip()}\n" if extra.strip() else "")


def section(path: Path, heading: str) -> str:
    """The markdown section ``## <heading>`` of a card (to its next ``## `` heading), or "" if absent."""
    if not path.is_file():
        return ""
    out, inside = [], False
    for line in path.read_text().splitlines():
        if line.startswith("## "):
            inside = line[3:].strip() == heading
        if inside:
            out.append(line)
    return "\n".join(out)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--run", required=True, type=Path, help="the training run folder (what crowdzoo train wrote)")
    p.add_argument("--method", default="hicrowd", choices=["hicrowd", "sarl", "crowdattn"],
                   help="which method's run: the card and files go to policies/<method>/")
    p.add_argument("--name", required=True, help="file stem under policies/<method>/ (e.g. synthetic_online_ppo)")
    p.add_argument("--keep-section", action="append", default=[], metavar="HEADING",
                   help="carry this ## section over from the card being replaced (e.g. 'Gaps to the paper')")
    p.add_argument("--eval", required=True, type=Path, help="crowdzoo eval --json of this checkpoint: on test for "
                   "a shipped checkpoint, on val (--split val) for one that is not shipped, whose card compares on val")
    p.add_argument("--status", required=True, help="the card's first paragraph: what it is and how good")
    p.add_argument("--title-extra", default="", help="appended to the title, e.g. ', nearest-pedestrian MPC'")
    p.add_argument("--compare", nargs="*", default=None,
                   help="result stems to compare with (default: hicrowd, mpc, mpc-nearest, orca, straight for "
                        "HiCrowd; the method itself, mpc, orca, straight for a baseline)")
    args = p.parse_args(argv)
    compare = args.compare if args.compare is not None else (
        ["hicrowd", "mpc", "mpc-nearest", "orca", "straight"] if args.method == "hicrowd"
        else [args.method, "mpc", "orca", "straight"])
    out = REPO / "policies" / args.method
    target = out / f"{args.name}.md"
    extra = "\n\n".join(filter(None, (section(target, h) for h in args.keep_section)))
    target.write_text(card(args.run, args.name, args.status, args.eval, compare, args.title_extra,
                           method=args.method, extra=extra))
    shutil.copyfile(args.run / "policy.pt", out / f"{args.name}.pt")
    shutil.copyfile(args.run / "curve.png", out / f"{args.name}_curve.png")
    shutil.copyfile(args.run / "curve.json", out / f"{args.name}_curve.json")
    print(f"wrote {out / (args.name + '.md')} and copied the checkpoint and curve")


if __name__ == "__main__":
    main()
