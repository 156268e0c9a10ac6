"""Sim-to-sim: does the MuJoCo robot follow the kinematic robot's path? And env-level MuJoCo steps/s.

Anchor: ≤ 5 cm RMS position error over a 20 s episode with the MPC baseline.

On the same test episodes (default: the first 20 synthetic test episodes, MPC baseline) it compares:

* **open loop**: the kinematic run's (v, ω) sequence replayed in MuJoCo (`MujocoCrowdSim`), among the
  pedestrians exactly where the kinematic run had them, over the whole kinematic episode. This isolates the
  robot's dynamics: the command steps the kinematic unicycle follows at once take the wheel servos ≈0.5 s
  (0 → 1 m/s), and heading errors from turn-rate transients are never corrected.
* **closed loop**: each backend runs its own policy loop (`MujocoWorld` vs `World`); the pedestrians are the
  backend's own (in the online setting they react to the robot each backend simulates).
* **1 mm nudge**: the kinematic world against itself with the robot started 1 mm aside (`nudged`), the floor
  under any closed-loop figure: the sampling MPC's choice among plans is discontinuous, so runs that differ by
  a millimetre can part by metres.

All of it runs for each ``--robot``: ``paper`` (HiCrowd's ideal unicycle, `DEFAULT`) and ``accel-limited``
(`crowdzoo.config.ACCEL_LIMITED_ROBOT`: both worlds and the MPC keep to 0.5 m/s² and 3 rad/s², commands the
torque-limited robot can follow). ``--rate-fraction`` also runs the paper robot's MPC with its output
rate-limited after the fact (`RateLimited`), for comparison.

Per episode: RMS and max of the time-aligned position error |p_mujoco(t) − p_kinematic(t)| over the steps both
runs have, the RMS *path* deviation (distance from each MuJoCo position to the kinematic path's polyline, which
ignores being late along the same path), and whether both runs agree on a collision (open loop: a MuJoCo
contact during the kinematic episode vs the kinematic collision; closed loop: both outcomes collision or
both not). Figures are medians (and means) over episodes.

Then the env-level control steps/s of `crowdzoo.vector_env(backend="mujoco")` (robot-only vector env, straight
policy actions, autoreset) with 20 and 60 pedestrians per episode (synthetic test episodes thinned or padded
to that crowd size), median over repeats, beside the kinematic backend's.

Usage::

    python benchmarks/sim2sim.py [--episodes 20] [--setting offline online] [--policy mpc] [--no-speed]
        [--speed-envs 1 8] [--speed-steps 300] [--repeats 3]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

import numpy as np

# benchmarks/mujoco.py is named like the mujoco package: run as a script, this folder must not shadow it.
_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or os.getcwd()) != _HERE]
sys.path.insert(0, os.path.dirname(_HERE))

from crowdzoo.config import DEFAULT, ROBOTS, with_robot  # noqa: E402

GOAL_RMS_M = 0.05
"""Anchor: RMS position error (m) over a 20 s episode."""


# ----------------------------------------------------------------------------------------------- runs
def closed_loop(policy, episodes, *, backend: str, human_policy: str, config=DEFAULT) -> list[dict]:
    """Run every episode to its end, all side by side in one world of the backend.

    Returns, per episode: ``poses`` (T+1, 3), ``controls`` (T, 2) clipped commands, ``human_pos`` (T+1, n, 2),
    ``human_active`` (T+1, n), ``collision`` per step (T,), ``outcome``.
    """
    from crowdzoo.envs.options import EnvOptions

    opts = EnvOptions(human_policy=human_policy, backend=backend, config=config,
                      max_humans_observed=config.world.max_humans_observed)
    B = len(episodes)
    world = opts.make_world(B)
    world.reset(list(episodes))
    policy.reset(np.arange(B))
    n = [ep.num_humans for ep in episodes]
    rec = [dict(poses=[world.robot_pose[b].copy()], controls=[], collision=[],
                human_pos=[world.human_pos[b, : n[b]].copy()], human_active=[world.human_active[b, : n[b]].copy()],
                outcome=None) for b in range(B)]
    while not world.done.all():
        obs, _ = world.observe()
        action = np.asarray(policy.act(obs), dtype=np.float64)
        live = ~world.done
        ev = world.step(np.where(live[:, None], action, 0.0))
        for b in np.flatnonzero(live):
            r = rec[b]
            r["poses"].append(world.robot_pose[b].copy())
            r["controls"].append(world.robot_control[b].copy())
            r["collision"].append(bool(ev.collision[b]))
            r["human_pos"].append(world.human_pos[b, : n[b]].copy())
            r["human_active"].append(world.human_active[b, : n[b]].copy())
            if ev.done[b]:
                r["outcome"] = "collision" if ev.collision[b] else ("success" if ev.goal[b] else "timeout")
    if hasattr(world, "close"):
        world.close()
    return [{k: (np.array(v) if isinstance(v, list) else v) for k, v in r.items()} for r in rec]


def open_loop(kin: dict, config=DEFAULT) -> dict:
    """Replay a kinematic run's commands in MuJoCo among the kinematic run's pedestrians.

    Returns ``poses`` (T+1, 3) and ``contact`` (T,) bool, over the whole kinematic episode (no early end).
    """
    from crowdzoo.mujoco.sim import MujocoCrowdSim

    hp, ha = kin["human_pos"], kin["human_active"]
    sim = MujocoCrowdSim(hp.shape[1], robot=config.robot, world=config.world)
    sim.reset(kin["poses"][0], hp[0], ha[0])
    poses, contact = [kin["poses"][0].copy()], []
    for t, (v, w) in enumerate(kin["controls"]):
        r = sim.step(v, w, hp[t + 1], ha[t + 1])
        poses.append(r.pose)
        contact.append(r.collided)
    sim.close()
    return {"poses": np.array(poses), "contact": np.array(contact, bool)}


def tracked(kin: dict, config=DEFAULT, gains=(4.0, 25.0, 8.0)) -> dict:
    """Follow a kinematic run's path in MuJoCo with a trajectory-tracking controller (Kanayama, Kimura,
    Miyazaki, Noguchi, "A stable tracking control method for an autonomous mobile robot", ICRA 1990): the
    kinematic (v_r, ω_r) as feed-forward plus feedback on the pose error to the kinematic pose at the same time,
    ``v = v_r cos e_θ + k_x e_x``, ``ω = ω_r + v_r (k_y e_y + k_θ sin e_θ)`` (errors in the robot frame),
    clipped to the limits. This is how a planner's unicycle path is executed on a real base, so it measures
    whether the physical robot can realise the kinematic path. Pedestrians as in `open_loop`.
    """
    from crowdzoo.core.robot import clip_control, wrap_angle
    from crowdzoo.mujoco.sim import MujocoCrowdSim

    kx, ky, kth = gains
    hp, ha, ref = kin["human_pos"], kin["human_active"], kin["poses"]
    sim = MujocoCrowdSim(hp.shape[1], robot=config.robot, world=config.world)
    sim.reset(ref[0], hp[0], ha[0])
    pose = ref[0].copy()
    poses, contact = [pose.copy()], []
    for t, (vr, wr) in enumerate(kin["controls"]):
        # aim at where the kinematic robot is after this step
        c, s = np.cos(pose[2]), np.sin(pose[2])
        dx, dy = ref[t + 1, 0] - pose[0], ref[t + 1, 1] - pose[1]
        ex, ey = c * dx + s * dy, -s * dx + c * dy
        eth = float(wrap_angle(np.array(ref[t + 1, 2] - pose[2])))
        u = clip_control(np.array([[vr * np.cos(eth) + kx * ex, wr + vr * (ky * ey + kth * np.sin(eth))]]),
                         config.robot)[0]
        r = sim.step(u[0], u[1], hp[t + 1], ha[t + 1])
        pose = np.asarray(r.pose, float)
        poses.append(pose.copy())
        contact.append(r.collided)
    sim.close()
    return {"poses": np.array(poses), "contact": np.array(contact, bool)}


# ----------------------------------------------------------------------------------------------- errors
def path_deviation(points: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Distance (m) from each of `points` (M, 2) to the polyline `path` (P, 2). Shape: (M,)."""
    a, b = path[:-1], path[1:]
    if len(a) == 0:
        return np.linalg.norm(points - path[0], axis=1)
    ab = b - a
    L2 = np.maximum((ab ** 2).sum(1), 1e-18)
    rel = points[:, None, :] - a[None]
    s = np.clip((rel * ab[None]).sum(-1) / L2[None], 0.0, 1.0)
    closest = a[None] + s[..., None] * ab[None]
    return np.linalg.norm(points[:, None, :] - closest, axis=-1).min(axis=1)


def compare(mj_poses: np.ndarray, kin_poses: np.ndarray) -> dict[str, float]:
    """Time-aligned RMS / max position error and RMS path deviation (m) over the common steps."""
    T = min(len(mj_poses), len(kin_poses))
    err = np.linalg.norm(mj_poses[:T, :2] - kin_poses[:T, :2], axis=1)
    dev = path_deviation(mj_poses[:T, :2], kin_poses[:, :2])
    return {"rms": float(np.sqrt(np.mean(err ** 2))), "max": float(err.max()),
            "path_rms": float(np.sqrt(np.mean(dev ** 2))), "seconds": (T - 1) * DEFAULT.world.dt}


class RateLimited:
    """Wraps a robot policy so that its (v, ω) changes by at most `fraction` of the MuJoCo robot's documented
    accelerations (`constants.LINEAR_ACCEL_LIMIT`, `YAW_ACCEL_LIMIT`) per step, from the previous command (the
    observation's v, ω): commands a torque-limited robot can follow, unlike the MPC's raw steps."""

    def __init__(self, inner, fraction: float):
        from crowdzoo.mujoco import constants as C

        self.inner, self.name = inner, f"{inner.name}+rate{fraction:g}"
        self.step = fraction * DEFAULT.world.dt * np.array([C.LINEAR_ACCEL_LIMIT, C.YAW_ACCEL_LIMIT])

    def reset(self, env_ids=None) -> None:
        self.inner.reset(env_ids)

    def act(self, obs: np.ndarray) -> np.ndarray:
        prev = np.asarray(obs[:, 0:2], np.float64)
        return prev + np.clip(np.asarray(self.inner.act(obs), np.float64) - prev, -self.step, self.step)


def nudged(episodes, metres: float = 1e-3):
    """The episodes with the robot starting `metres` further along +x: a perturbation far below anything a
    physics engine changes, to measure how far the policy's own closed loop drifts from a 1 mm difference."""
    return [dataclasses.replace(ep, robot_start=np.asarray(ep.robot_start, float) + [metres, 0.0]) for ep in episodes]


def sim2sim(episodes, *, setting: str, policy_name: str = "mpc", rate_fraction: float | None = None,
            config=DEFAULT, noise_floor: bool = True) -> dict:
    from crowdzoo.policies.base import make_policy

    def make():
        p = make_policy(policy_name, config=config)
        return p if rate_fraction is None else RateLimited(p, rate_fraction)

    human_policy = {"online": "orca", "offline": "replay"}[setting]
    kin = closed_loop(make(), episodes, backend="kinematic", human_policy=human_policy, config=config)
    mj = closed_loop(make(), episodes, backend="mujoco", human_policy=human_policy, config=config)
    kin2 = (closed_loop(make(), nudged(episodes), backend="kinematic", human_policy=human_policy, config=config)
            if noise_floor else [None] * len(kin))
    rows = []
    for k, m, k2 in zip(kin, mj, kin2):
        ol = open_loop(k, config)
        o = compare(ol["poses"], k["poses"])
        c = compare(m["poses"], k["poses"])
        tr = tracked(k, config)
        row = {
            "open": o, "closed": c, "tracked": compare(tr["poses"], k["poses"]),
            "tracked_agree": bool(tr["contact"].any()) == (k["outcome"] == "collision"),
            "open_agree": bool(ol["contact"].any()) == (k["outcome"] == "collision"),
            "closed_agree": (m["outcome"] == "collision") == (k["outcome"] == "collision"),
            "kin_outcome": k["outcome"], "mj_outcome": m["outcome"],
            "kin_collision": k["outcome"] == "collision",
        }
        if k2 is not None:
            row["nudged"] = compare(k2["poses"], k["poses"])
            row["nudged_agree"] = (k2["outcome"] == "collision") == (k["outcome"] == "collision")
        rows.append(row)
    return {"rows": rows}


def _summary(rows, key, label=None) -> str:
    rms = np.array([r[key]["rms"] for r in rows])
    mx = np.array([r[key]["max"] for r in rows])
    prms = np.array([r[key]["path_rms"] for r in rows])
    sec = np.array([r[key]["seconds"] for r in rows])
    ok = (rms <= GOAL_RMS_M).mean()
    agree = np.mean([r[f"{key}_agree"] for r in rows])
    return (f"{label or key + ' loop':>22} | {100 * np.median(rms):6.1f} / {100 * rms.mean():6.1f} | "
            f"{100 * np.median(mx):6.1f} / {100 * mx.max():6.1f} | {100 * np.median(prms):6.1f} / {100 * prms.mean():6.1f}"
            f" | {100 * ok:5.0f} % | {100 * agree:5.0f} % | {np.median(sec):5.1f}")


# ----------------------------------------------------------------------------------------------- speed
def _crowd_of(episode, n: int):
    """`episode` with exactly n pedestrians: its first n tracks, or copies of its tracks shifted sideways."""
    k = episode.num_humans
    idx = np.arange(n) % max(k, 1)
    shift = np.zeros((n, 2))
    shift[:, 1] = 1.3 * (np.arange(n) // max(k, 1))  # copies walk beside the originals
    active = episode.human_active[:, idx]
    pos = np.where(active[..., None], episode.human_positions[:, idx] + shift, 0.0)
    start_d = np.linalg.norm(pos[0] - np.asarray(episode.robot_start), axis=-1)
    active = active.copy()
    active[0] &= start_d >= DEFAULT.world.collision_distance + 0.1  # never start inside the robot
    return dataclasses.replace(
        episode, name=f"{episode.name}/crowd{n}", human_positions=pos,
        human_velocities=np.where(active[..., None], episode.human_velocities[:, idx], 0.0),
        human_active=active, human_goals=episode.human_goals[idx] + shift,
        human_pref_speed=episode.human_pref_speed[idx],
    )


def env_speed(num_humans: int, num_envs: int, steps: int, repeats: int, backend: str) -> float:
    """Median control steps/s (env steps: num_envs per vector step) of the vector env."""
    import crowdzoo
    from crowdzoo.scenarios import get_episodes

    test = get_episodes("synthetic", "test")
    eps = [_crowd_of(test[i], num_humans) for i in range(16)]
    env = crowdzoo.vector_env(num_envs, episodes=eps, backend=backend, human_policy="orca")
    rng = np.random.default_rng(0)
    rates = []
    for rep in range(repeats + 1):
        env.reset(seed=rep)
        actions = rng.uniform([0.3, -1.0], [1.0, 1.0], (steps, num_envs, 2))
        t0 = time.perf_counter()
        for k in range(steps):
            env.step(actions[k])
        if rep:  # the first run warms up (numba, model compilation)
            rates.append(steps * num_envs / (time.perf_counter() - t0))
    return float(np.median(rates))


def report(eps, *, robot: str, setting: str, args) -> None:
    """Print one sim-to-sim table: `robot` ("paper" / "accel-limited") in `setting`."""
    config = with_robot(robot)
    res = sim2sim(eps, setting=setting, policy_name=args.policy, config=config)
    rows = res["rows"]
    rb = config.robot
    limits = ("no acceleration limits" if not rb.accel_limited else
              f"accelerations <= {rb.max_accel} m/s^2, {rb.max_yaw_accel} rad/s^2")
    print(f"\nsim-to-sim, {args.policy}, {robot} robot ({limits}), synthetic test 0-{args.episodes - 1}, "
          f"{setting} (anchor: RMS <= {100 * GOAL_RMS_M:.0f} cm over a 20 s episode)")
    hdr = (f"{'':>22} | RMS cm med/mean | max cm med/max | path RMS cm med/mean | RMS<=5cm | "
           f"coll. agree | s compared (median)")
    print(hdr)
    print("-" * len(hdr))
    print(_summary(rows, "open"))
    print(_summary(rows, "tracked"))
    print(_summary(rows, "closed"))
    print(_summary(rows, "nudged", "kinematic, 1 mm nudge"))
    if args.rate_fraction > 0 and not rb.accel_limited:
        rl = sim2sim(eps, setting=setting, policy_name=args.policy, rate_fraction=args.rate_fraction)["rows"]
        print(_summary(rl, "open", f"open, rate-lim. {args.rate_fraction:g}"))
        print(_summary(rl, "closed", f"closed, rate-lim. {args.rate_fraction:g}"))
    kc = sum(r["kin_collision"] for r in rows)
    mc = sum(r["mj_outcome"] == "collision" for r in rows)
    print(f"collisions: kinematic {kc}/{len(rows)}, MuJoCo closed loop {mc}/{len(rows)}; outcomes equal in "
          f"{sum(r['kin_outcome'] == r['mj_outcome'] for r in rows)}/{len(rows)}")
    if args.verbose:
        for i, r in enumerate(rows):
            print(f"  ep {i:3d} {r['kin_outcome']:>9} {r['mj_outcome']:>9}  open rms {100 * r['open']['rms']:5.1f} "
                  f"max {100 * r['open']['max']:5.1f} path {100 * r['open']['path_rms']:5.1f} | closed rms "
                  f"{100 * r['closed']['rms']:5.1f} max {100 * r['closed']['max']:5.1f} path "
                  f"{100 * r['closed']['path_rms']:5.1f}  ({r['closed']['seconds']:.1f} s)")


def figure(path, episode, *, setting: str = "offline", policy_name: str = "mpc") -> None:
    """Paths of one episode: the kinematic run, its commands replayed in MuJoCo, and MuJoCo's own closed loop,
    for the paper robot and the acceleration-limited one, plus the open-loop error over time."""
    from crowdzoo.policies.base import make_policy
    from crowdzoo.viz.figures import _new_figure, _save

    human_policy = {"online": "orca", "offline": "replay"}[setting]
    fig = _new_figure((13.5, 4.6), 110)
    axes = fig.subplots(1, 3, width_ratios=[1, 1, 1.15])
    errors = {}
    for ax, robot in zip(axes[:2], ("paper", "accel-limited")):
        cfg = with_robot(robot)
        kin = closed_loop(make_policy(policy_name, config=cfg), [episode], backend="kinematic",
                          human_policy=human_policy, config=cfg)[0]
        mj = closed_loop(make_policy(policy_name, config=cfg), [episode], backend="mujoco",
                         human_policy=human_policy, config=cfg)[0]
        ol = open_loop(kin, cfg)
        T = min(len(ol["poses"]), len(kin["poses"]))
        err = np.linalg.norm(ol["poses"][:T, :2] - kin["poses"][:T, :2], axis=1)
        errors[robot] = err
        hp, ha = kin["human_pos"], kin["human_active"]
        for i in range(hp.shape[1]):
            ax.plot(hp[ha[:, i], i, 0], hp[ha[:, i], i, 1], color="0.82", lw=0.6, zorder=1)
        ax.plot(kin["poses"][:, 0], kin["poses"][:, 1], color="k", lw=2.0, label="kinematic", zorder=3)
        ax.plot(ol["poses"][:, 0], ol["poses"][:, 1], color="tab:orange", lw=1.6, ls="--",
                label="MuJoCo, same commands", zorder=4)
        ax.plot(mj["poses"][:, 0], mj["poses"][:, 1], color="tab:blue", lw=1.2, alpha=0.8,
                label="MuJoCo, own MPC loop", zorder=2)
        ax.plot(*episode.robot_start, "o", color="k", ms=6, zorder=5)
        ax.plot(*episode.robot_goal, "*", color="tab:green", ms=14, zorder=5)
        rms = float(np.sqrt(np.mean(err ** 2)))
        ax.set_title(f"{robot} robot (same commands: {100 * rms:.1f} cm RMS)", fontsize=10)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("y (m)")
    axes[0].legend(loc="best", fontsize=8)
    ax = axes[2]
    for robot, err in errors.items():
        ax.plot(np.arange(len(err)) * DEFAULT.world.dt, 100 * err, label=robot)
    ax.axhline(100 * GOAL_RMS_M, color="tab:red", ls=":", label="5 cm goal")
    ax.set_yscale("log")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("MuJoCo - kinematic, same commands (cm)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    fig.suptitle(f"sim-to-sim, {policy_name}, {episode.name} ({setting})")
    _save(fig, path)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--setting", nargs="+", default=["offline", "online"], choices=["offline", "online"])
    p.add_argument("--policy", default="mpc")
    p.add_argument("--no-speed", action="store_true", help="skip the env-level steps/s")
    p.add_argument("--no-sim2sim", action="store_true", help="only the env-level steps/s")
    p.add_argument("--speed-envs", type=int, nargs="+", default=[1, 8])
    p.add_argument("--speed-steps", type=int, default=300)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--verbose", action="store_true", help="one line per episode")
    p.add_argument("--rate-fraction", type=float, default=0.0,
                   help="also run the paper robot's policy rate-limited to this fraction of the MuJoCo robot's "
                        "accelerations (0: skip)")
    p.add_argument("--robot", nargs="+", default=list(ROBOTS), choices=sorted(ROBOTS),
                   help="paper: HiCrowd's ideal unicycle; accel-limited: crowdzoo.config.ACCEL_LIMITED_ROBOT, "
                        "whose limits both backends and the MPC obey")
    p.add_argument("--figure", default=None, help="also draw synthetic test episode --figure-episode here (.png)")
    p.add_argument("--figure-episode", type=int, default=0)
    args = p.parse_args(argv)

    from crowdzoo.scenarios import get_episodes

    if args.figure:
        figure(args.figure, get_episodes("synthetic", "test")[args.figure_episode], policy_name=args.policy)
        print(f"wrote {args.figure}")

    if not args.no_sim2sim:
        test = get_episodes("synthetic", "test")
        eps = [test[i] for i in range(args.episodes)]
        for robot in args.robot:
            for setting in args.setting:
                report(eps, robot=robot, setting=setting, args=args)

    if not args.no_speed:
        print(f"\nenv-level control steps/s, crowdzoo.vector_env (online ORCA pedestrians, autoreset), "
              f"{args.speed_steps} vector steps x {args.repeats} (median); one env step = 0.1 s")
        hdr = f"{'humans':>6} | {'envs':>4} | {'mujoco steps/s':>14} | {'kinematic steps/s':>17}"
        print(hdr)
        print("-" * len(hdr))
        for n in (20, 60):
            for B in args.speed_envs:
                mj = env_speed(n, B, args.speed_steps, args.repeats, "mujoco")
                kn = env_speed(n, B, args.speed_steps, args.repeats, "kinematic")
                print(f"{n:>6} | {B:>4} | {mj:>14,.0f} | {kn:>17,.0f}")


if __name__ == "__main__":
    main()
