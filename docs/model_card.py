"""Write the model card of a HiCrowd training run into policies/hicrowd/, with its checkpoint and curve.

It reads the run folder that ``crowdzoo train hicrowd --out RUN`` wrote (train.json, curve.json, curve.png,
policy.pt) and the test-set results that ``crowdzoo eval ... --json`` wrote, and copies the checkpoint and the
curve next to the card::

    python docs/model_card.py --run runs/hicrowd/ppo_synthetic_online --name synthetic_online_ppo \\
        --eval docs/results/hicrowd-ppo_synthetic_online.json --status "Trained with PPO ..."

The comparison rows come from ``docs/results/<method>_<dataset>_<setting>.json`` for ``--compare``.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SETTING_WORDS = {"online": "online (ORCA pedestrians)", "offline": "offline (replayed tracks)"}
DATASET_WORDS = {"synthetic": "synthetic", "eth_ucy": "ETH-UCY"}
LABELS = {"hicrowd": "hicrowd (default SAC checkpoint)", "hicrowd-nearest": "hicrowd (SAC, nearest-pedestrian MPC)",
          "hicrowd-anchor": "hicrowd (SAC, nearest-pedestrian MPC, carrot prior + anchor)",
          "hicrowd-margin": "hicrowd (SAC, margin-cost MPC, carrot prior + anchor)",
          "hicrowd-lookahead": "hicrowd (SAC, margin cost + lookahead MPC, carrot prior + anchor, usual held-out)",
          "hicrowd-lookahead-time": "hicrowd (the same, `--heldout time`)",
          "hicrowd-plan": "hicrowd (SAC, margin cost + lookahead MPC, space-time plan prior + anchor)",
          "hicrowd-plan-time": "hicrowd (SAC, lookahead MPC, plan prior + anchor, `--heldout time`)"}


def _row(name: str, m: dict) -> str:
    return (f"| {name} | {m['SR']:.3f} | {m['CR']:.3f} | {m['TR']:.3f} | {m['NT']:.2f} | {m['PL']:.2f} | "
            f"{m['MP']:.2f} | {m['FF']:.3f} |")


def _algorithm(opts: dict) -> str:
    hidden = "×".join(str(h) for h in opts["hidden"])
    if opts["algo"] == "ppo":
        return (f"PPO (rsl-rl-lib 5 `OnPolicyRunner`): {opts['num_envs']} envs × {opts['ppo_steps_per_env']} "
                f"decisions per update, {opts['ppo_epochs']} epochs × {opts['ppo_minibatches']} minibatches, "
                f"lr {opts['ppo_learning_rate']:g}, entropy {opts['ppo_entropy_coef']:g}, initial std "
                f"{opts['ppo_init_std']:g}, {hidden} ELU MLPs")
    return (f"SAC (stable-baselines3), `HiCrowdSAC`: γ 0.99, batch {opts['batch_size']}, lr 3e-4 actor / 1e-3 "
            f"critic / 1e-3 entropy, one gradient step per transition, {opts['num_envs']} envs, {hidden} ReLU "
            f"MLPs, {opts['learning_starts']} random transitions first")


def _actor(opts: dict) -> str:
    text = _prior(opts)
    w = float(opts.get("prior_anchor") or 0.0)
    if w > 0:
        text += (f"; anchored to the prior (`--prior-anchor {w:g}`): SAC's actor loss gains "
                 f"{w:g} · mean ‖f − p‖² (m²) over each minibatch")
    return text


def _prior(opts: dict) -> str:
    if opts.get("prior") == "goal":
        return ("residual on the goal prior (`prior: goal`): follow point = 5 m · tanh(net(obs) + atanh(p/5)), p the "
                "goal capped at 4 m; the untrained actor aims where the MPC baseline does")
    if opts.get("prior") == "carrot":
        return ("residual on the carrot prior (`prior: carrot`): follow point = 5 m · tanh(net(obs) + atanh(p/5)), p "
                "towards the goal at its distance clipped to [1, 4] m; the untrained actor aims the MPC 1 m ahead "
                "near the goal, so that it drives through the goal instead of hovering outside its radius")
    if opts.get("prior") == "plan":
        from crowdzoo.control.planner import PlannerConfig

        c = PlannerConfig()
        return ("residual on the space-time plan prior (`prior: plan`): follow point = 5 m · tanh(net(obs) + "
                f"atanh(p/5)), p where `SpaceTimePlanner` (`crowdzoo/control/planner.py`: {c.horizon:g} s ahead in "
                f"{c.step:g} s steps on {c.cell * 100:g} cm cells, clearance {c.clearance:g} m + {c.growth:g} m/s · t "
                f"from each observed pedestrian's constant-velocity prediction) has the robot after {c.follow_time:g} s, "
                "the carrot where the goal is closer than that or no position stays clear; the observation carries p "
                "in two more entries, and the deployed policy computes it itself once per decision")
    return "the network's output clipped to the ±5 m square (`prior: none`): it starts from no knowledge of the goal"


def _mpc(mpc: dict) -> str:
    if "margin" in mpc:
        who = "the nearest pedestrian" if mpc.get("safety") == "nearest" else "each observed pedestrian"
        preset = "`LOOKAHEAD_MPC`" if mpc.get("lookahead") else "`MARGIN_MPC`"
        text = (f"the margin cost (`SamplingMPC({', '.join(f'{k}={v!r}' for k, v in mpc.items())})`, "
                f"{preset}, recorded in the checkpoint): per step {who} costs "
                f"{mpc.get('safety_weight', 1.0):g}·exp(d_c − d) + {mpc.get('margin_weight', 0.0):g}·max(0, "
                f"{mpc['margin']:g} m − d) in place of the paper's exp(d_c − d)")
        if mpc.get("lookahead"):
            whose = "the worst pedestrian's" if mpc.get("safety") == "nearest" else "each pedestrian's"
            text += (f", and each plan is also charged, as one more horizon step (weight "
                     f"{mpc.get('lookahead_weight', 1.0):g}), for that term at {whose} closest approach over the "
                     f"{mpc['lookahead']:g} s after the horizon, the robot going on straight at its last speed")
        return text
    if mpc.get("safety") == "nearest":
        return "the nearest-pedestrian safety term (`SamplingMPC(safety=\"nearest\")`, recorded in the checkpoint)"
    return "the default `SamplingMPC` (the paper's J_safe over all observed pedestrians)"


def _data_row(dataset: str, opts: dict) -> str:
    if opts.get("heldout", "spread") == "time":
        from crowdzoo.train.common import HELDOUT_TIME_FRACTION

        return (f"| data | the {dataset} train split; {opts['eval_episodes']} train episodes from the last "
                f"{HELDOUT_TIME_FRACTION:.0%} of each recording's train range held out for the learning curve "
                "(`--heldout time`), and only the episodes that end before that range trained on |")
    return (f"| data | the {dataset} train split; {opts['eval_episodes']} evenly spaced train episodes held out for "
            "the learning curve |")


def card(run: Path, name: str, status: str, eval_json: Path, compare: list[str], title_extra: str = "") -> str:
    train = json.loads((run / "train.json").read_text())
    curve = json.loads((run / "curve.json").read_text())
    opts = train["options"]
    ds, st, algo = opts["dataset"], opts["setting"], opts["algo"]
    mpc = opts.get("mpc_options") or {}
    flags = "" if not mpc.get("safety") else f" --mpc-safety {mpc['safety']}"
    for key, flag in (("safety_weight", "--mpc-safety-weight"), ("margin", "--mpc-margin"),
                      ("margin_weight", "--mpc-margin-weight"), ("lookahead", "--mpc-lookahead"),
                      ("lookahead_weight", "--mpc-lookahead-weight")):
        if key in mpc:
            flags += f" {flag} {mpc[key]:g}"
    from crowdzoo.train.hicrowd import HiCrowdTrainOptions as defaults

    if algo == "sac" and opts.get("prior", defaults.prior) != defaults.prior:
        flags += f" --prior {opts['prior']}"
    if opts.get("prior_anchor", defaults.prior_anchor) != defaults.prior_anchor:
        flags += f" --prior-anchor {opts['prior_anchor']:g}"
    if opts.get("eval_episodes", defaults.eval_episodes) != defaults.eval_episodes:
        flags += f" --eval-episodes {opts['eval_episodes']}"
    if opts.get("heldout", defaults.heldout) != defaults.heldout:
        flags += f" --heldout {opts['heldout']}"
    env = "CROWDZOO_DATA=/path/to/eth_ucy " if ds == "eth_ucy" else ""
    cmd = (f"{env}crowdzoo train hicrowd --algo {algo} --dataset {ds} --setting {st} "
           f"--transitions {opts['transitions']} --seed {opts['seed']}{flags} \\\n    --out runs/hicrowd/{name}\n"
           f"cp runs/hicrowd/{name}/policy.pt policies/hicrowd/{name}.pt")
    ev = json.loads(eval_json.read_text())
    lines = [
        f"# HiCrowd ({algo.upper()}), {DATASET_WORDS[ds]}, {SETTING_WORDS[st]}{title_extra}: `{name}.pt`",
        "",
        f"**Status: {status}**",
        "",
        "## How it was made",
        "",
        "```",
        cmd,
        "```",
        "",
        "| | |",
        "|---|---|",
        f"| algorithm | {_algorithm(opts)} |",
        f"| actor | {_actor(opts)} |",
        f"| MPC | {_mpc(mpc)} |",
        "| reward | r_goal (+10 on arrival, −10 on a collision, which ends the episode) + 1·r_dist "
        "(m of progress) + λ_f·r_follow (seconds spent following a goal-compatible flow), each summed over the 10 "
        f"control steps of a decision (`RewardConfig`); λ_f = {opts['lambda_follow']:g} |",
        f"| transitions | {train['transitions']:,} decisions ({train['train_episodes']:,} training episodes) |",
        f"| snapshot | {train['selected_at']:,} transitions: the best held-out point after the initial one (success, "
        "then return); `policy_last.pt` of the run holds the final weights |",
        f"| seed | {opts['seed']} |",
        f"| wall time | {train['wall_time_s']:,.0f} s in total, {train['eval_time_s']:.0f} s of it held-out evaluation: "
        f"{train['transitions_per_s']:.0f} transitions/s on 2 CPU cores (shared with other jobs while it ran) |",
        _data_row(DATASET_WORDS[ds], opts),
        "| file | the actor only, loaded with `torch.load(weights_only=True)` |",
        "",
        "Action: a follow point in the robot frame, in the square ±r_obs = ±5 m. The sampling MPC holds it fixed",
        "in the world for 10 control steps.",
        "",
        "## Learning curve (held-out train episodes, deterministic policy)",
        "",
        f"![curve]({name}_curve.png)",
        "",
        "| transitions | " + " | ".join(f"{t / 1000:.0f}k" for t in curve["transitions"]) + " |",
        "|---|" + "---|" * len(curve["transitions"]),
        "| success rate | " + " | ".join(f"{x:.2f}" for x in curve["success_rate"]) + " |",
        "| return | " + " | ".join(f"{x:.1f}" for x in curve["return"]) + " |",
        "",
        f"## Evaluation (all {ev['episodes']} {DATASET_WORDS[ds]} test episodes, {st}, kinematic backend)",
        "",
        f"`{env}crowdzoo eval --policy NAME --dataset {ds} --setting {st} --json docs/results/NAME_{ds}_{st}.json` "
        f"(this one: `--policy hicrowd --checkpoint policies/hicrowd/{name}.pt`)",
        "",
        "| Method | SR | CR | TR | NT | PL | MP | FF |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
        _row("hicrowd (this)", ev["metrics"]),
    ]
    for method in compare:
        path = REPO / "docs" / "results" / f"{method}_{ds}_{st}.json"
        if path.is_file():
            lines.append(_row(LABELS.get(method, method), json.loads(path.read_text())["metrics"]))
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--run", required=True, type=Path, help="the training run folder (crowdzoo train --out)")
    p.add_argument("--name", required=True, help="file stem under policies/hicrowd/ (e.g. synthetic_online_ppo)")
    p.add_argument("--eval", required=True, type=Path, help="crowdzoo eval --json of this checkpoint")
    p.add_argument("--status", required=True, help="the card's first paragraph: what it is and how good")
    p.add_argument("--title-extra", default="", help="appended to the title, e.g. ', nearest-pedestrian MPC'")
    p.add_argument("--compare", nargs="*", default=["hicrowd", "mpc", "mpc-nearest", "orca", "straight"])
    args = p.parse_args(argv)
    out = REPO / "policies" / "hicrowd"
    (out / f"{args.name}.md").write_text(card(args.run, args.name, args.status, args.eval, args.compare, args.title_extra))
    shutil.copyfile(args.run / "policy.pt", out / f"{args.name}.pt")
    shutil.copyfile(args.run / "curve.png", out / f"{args.name}_curve.png")
    shutil.copyfile(args.run / "curve.json", out / f"{args.name}_curve.json")
    print(f"wrote {out / (args.name + '.md')} and copied the checkpoint and curve")


if __name__ == "__main__":
    main()
