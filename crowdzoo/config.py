"""One source of truth for every constant crowdzoo uses.

Each field is a typed, frozen dataclass attribute whose default is the value of the paper it comes from,
with a one-line docstring naming that paper. Code that needs a constant takes the config object and reads
the field; no module repeats a number that lives here.

"HiCrowd" below is Zhu, Yang, Magnusson, Wang, "HiCrowd: Hierarchical Crowd Flow Alignment for Dense Human
Environments". "ORCA" is van den Berg, Guy, Lin, Manocha, "Reciprocal n-body collision avoidance", ISRR 2011,
with the parameters of its RVO2 library.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any


def _check_known(cls: type, kwargs: dict[str, Any]) -> None:
    valid = sorted(f.name for f in fields(cls))
    unknown = sorted(set(kwargs) - set(valid))
    if unknown:
        raise TypeError(f"{cls.__name__}: unknown option(s) {unknown}; valid options are {valid}")


class _Config:
    """Mixin: `Cfg.make(**kw)` rejects unknown keys with the list of valid ones; `cfg.replace(**kw)` too."""

    @classmethod
    def make(cls, **kwargs: Any):
        _check_known(cls, kwargs)
        return cls(**kwargs)

    def replace(self, **kwargs: Any):
        _check_known(type(self), kwargs)
        return replace(self, **kwargs)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-friendly fields (tuples as lists), e.g. for checkpoint metadata."""
        return {f.name: list(v) if isinstance(v := getattr(self, f.name), tuple) else v for f in fields(self)}

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None):
        """Inverse of `to_dict`; keys this version does not know are ignored (older checkpoints load)."""
        names = {f.name for f in fields(cls)}
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in (d or {}).items() if k in names})


@dataclass(frozen=True)
class RobotConfig(_Config):
    """The unicycle robot of HiCrowd: state (x, y, θ), control (v, ω)."""

    v_max: float = 1.0
    """Maximum forward speed (m/s). HiCrowd: v ≤ 1 m/s."""
    v_min: float = 0.0
    """Minimum forward speed (m/s). HiCrowd's robot does not drive backwards."""
    omega_max: float = 3.14
    """Maximum turn rate |ω| (rad/s). HiCrowd: |ω| ≤ 3.14 rad/s."""
    radius: float = 0.25
    """Robot body radius (m), used when pedestrians avoid it with ORCA and for drawing."""
    max_accel: float | None = None
    """Largest |Δv| per second (m/s²) the robot's drive accepts, or None: HiCrowd's ideal unicycle takes any
    (v, ω) at once. When set, both backends move each step's command at most max_accel·dt from the previous
    one (the acceleration limits of a base controller, such as ROS's diff_drive_controller), and the MPC plans
    within that limit. `ACCEL_LIMITED_ROBOT` is a documented set."""
    max_yaw_accel: float | None = None
    """Largest |Δω| per second (rad/s²), or None (no limit); see `max_accel`."""

    def __post_init__(self) -> None:
        for name in ("max_accel", "max_yaw_accel"):
            a = getattr(self, name)
            if a is not None and not (isinstance(a, (int, float)) and math.isfinite(a) and a > 0):
                raise ValueError(f"RobotConfig.{name} must be None or a positive finite number, got {a!r}")

    @property
    def accel_limited(self) -> bool:
        """True when either acceleration limit is set."""
        return self.max_accel is not None or self.max_yaw_accel is not None


@dataclass(frozen=True)
class WorldConfig(_Config):
    """The batched kinematic world: time step, events and the robot's observation."""

    dt: float = 0.1
    """Control time step (s). HiCrowd runs its MPC at 10 Hz."""
    collision_distance: float = 0.5
    """d_c (m): a robot–pedestrian centre distance below this is a collision. HiCrowd: d_c = 0.5 m."""
    goal_radius: float = 0.3
    """The goal counts as reached when the robot's centre is within this distance (m)."""
    timeout_factor: float = 3.0
    """Time limit = timeout_factor × straight-line time at v_max. HiCrowd: 3×."""
    observation_radius: float = 5.0
    """r_obs (m): the robot observes pedestrians within this range. HiCrowd: r_obs = 5 m."""
    max_humans_observed: int = 10
    """K: the robot observes at most this many pedestrians, nearest first."""
    human_radius: float = 0.25
    """Pedestrian radius (m) used by ORCA; d_c = robot radius + human radius by default."""
    stop_speed: float = 0.05
    """Speed (m/s) under which the robot counts as stopped for the freezing frequency FF."""
    scan_beams: int = 72
    """Beams of the robot's range scan to r_obs, appended to its observation on map scenarios only (5° apart;
    crowdzoo's choice, the obstacle-free datasets of HiCrowd have no scan)."""
    roadmap_margin: float = 0.1
    """Clearance (m) pedestrians' and the robot's roadmap routes keep beyond the agent's radius
    (`crowdzoo.core.roadmap`: inflation = radius + margin)."""


@dataclass(frozen=True)
class OrcaConfig(_Config):
    """ORCA pedestrians. Defaults follow the CrowdNav/HiCrowd simulators' ORCA humans."""

    neighbor_dist: float = 10.0
    """Neighbours closer than this (m, strict) are considered. RVO2 / CrowdNav default."""
    max_neighbors: int = 10
    """At most this many neighbours, nearest first. RVO2 / CrowdNav default."""
    time_horizon: float = 5.0
    """ORCA time horizon τ (s). RVO2 / CrowdNav default."""
    max_speed: float = 1.0
    """Default pedestrian maximum speed (m/s) for synthetic flows. ETH-UCY online uses 1.75 (below)."""
    eth_ucy_max_speed: float = 1.75
    """Maximum speed (m/s) of online (reactive) ETH-UCY pedestrians. HiCrowd: 1.75 m/s."""
    goal_tolerance: float = 0.3
    """A pedestrian that comes this close (m) to its destination leaves the scene."""
    time_horizon_obst: float = 2.0
    """ORCA time horizon for static obstacles (s), RVO2's ``timeHorizonObst`` (crowdzoo's choice; RVO2's examples
    use 5-10 s in open obstacle fields). An edge takes no share of the avoidance, and a longer horizon makes it
    constrain velocities from farther away, so pedestrians brake earlier at door frames and corners; 2 s (about
    2 m at walking speed) is enough to keep them off the walls (no centre nearer an edge than its radius over a
    corridor episode). Measured robot-free on 6 episodes each: doorway mean speed 0.84 m/s at 2 s against
    0.81 m/s at 5 s, time below 0.3 m/s 4.7 % against 5.9 %; corridor 0.83 against 0.83 m/s, 4.9 against
    5.7 %."""


@dataclass(frozen=True)
class MPCConfig(_Config):
    """The low-level sampling MPC of HiCrowd (Sec. III-B)."""

    horizon: int = 10
    """H: prediction horizon in control steps. HiCrowd: H = 10."""
    beta: float = 0.9
    """β: discount of the safety cost over the horizon. HiCrowd: β = 0.9."""
    collision_distance: float = 0.5
    """d_c (m) inside J_safe = Σ_τ β^τ Σ_i exp(d_c − d_τ^i). HiCrowd: d_c = 0.5 m."""
    steps_per_decision: int = 10
    """MPC control steps run for each high-level follow-point decision. HiCrowd: 10."""


FOLLOW_POINTS = ("goal", "carrot", "plan")
"""Where an MPC aims (`crowdzoo.control.follow.follow_point`): the goal (the paper's `mpc` baseline), the carrot
1 m ahead towards it, or the space-time planner's point."""

FOLLOW_HOLDS = ("point", "residual")
"""What a HiCrowd decision holds for its control steps (`crowdzoo.control.follow`, "What is held"): the follow
point fixed in the world (the paper's), or the actor's offset from the plan prior, which is replanned every step."""

SAFETY_TERMS = ("all", "nearest")
"""`MPCCost.safety`: J_safe sums over every observed pedestrian (the paper's equation) or takes the nearest (the
public HiCrowd code)."""


@dataclass(frozen=True)
class MPCCost(_Config):
    """The safety part of the sampling MPC's cost (`crowdzoo.control.mpc`, module docstring, gives the equations).

    Per pedestrian and horizon step the MPC pays w_s · exp(d_c − d) + w_m · max(0, m − d), summed over the observed
    pedestrians (``safety="all"``) or for the nearest only; with ``lookahead`` T > 0 each plan is also charged, as
    one more discounted step, for every pedestrian's closest approach over the T s after the horizon. The defaults
    are the paper's J_safe; `MPC_COSTS` names the presets, and `mpc_cost` resolves a name with field overrides.
    """

    safety: str = "all"
    """"all" (HiCrowd's equation: Σ_i over observed pedestrians) or "nearest" (the public HiCrowd code's max_i)."""
    safety_weight: float = 1.0
    """w_s of the exp(d_c − d) term. HiCrowd: 1."""
    margin: float = 0.0
    """m (m): distance inside which the hinge w_m · (m − d) adds (0: off, the paper's cost)."""
    margin_weight: float = 0.0
    """w_m: weight of the margin hinge, per m inside the margin (0: off)."""
    lookahead: float = 0.0
    """T (s): seconds past the horizon over which each pedestrian's closest approach is priced (0: off)."""
    lookahead_weight: float = 1.0
    """w_T: weight of the lookahead term, relative to one horizon step."""

    def __post_init__(self) -> None:
        if self.safety not in SAFETY_TERMS:
            raise ValueError(f"unknown safety {self.safety!r}; valid values are {list(SAFETY_TERMS)}")
        for name in ("safety_weight", "margin", "margin_weight", "lookahead", "lookahead_weight"):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, (int, float)) or not (math.isfinite(val) and val >= 0.0):
                raise ValueError(f"MPCCost.{name} must be finite and ≥ 0, got {val!r}")

    @property
    def preset(self) -> str | None:
        """The name of the `MPC_COSTS` preset equal to this cost, or None for an unnamed one."""
        return next((k for k, v in MPC_COSTS.items() if v == self), None)

    def to_record(self) -> dict[str, Any]:
        """{"preset": name or None, **fields}: how checkpoints and results record a cost."""
        return {"preset": self.preset, **self.to_dict()}


MPC_COSTS: dict[str, MPCCost] = {
    "paper": MPCCost(),
    "nearest": MPCCost(safety="nearest"),
    "margin": MPCCost(safety="nearest", safety_weight=0.1, margin=0.6, margin_weight=20.0),
    "lookahead": MPCCost(safety="nearest", safety_weight=0.1, margin=0.65, margin_weight=20.0, lookahead=2.0),
}
"""Named MPC costs. ``paper``: HiCrowd's J_safe over all observed pedestrians. ``nearest``: the public HiCrowd
code's term, the nearest pedestrian only. ``margin``: a weak repulsion plus a steep hinge inside 0.6 m of the nearest
pedestrian. ``lookahead``: the margin cost (0.65 m) plus a 2 s closest-approach lookahead. The margin and lookahead
values were chosen on ETH-UCY train episodes (`docs/experiments.md`, "MPC costs")."""


def mpc_cost(cost: "str | MPCCost | dict | None" = None, **overrides: Any) -> MPCCost:
    """An `MPCCost` from a preset name (a key of `MPC_COSTS`), an `MPCCost`, a recorded dict (`to_record`, or the
    bare fields older checkpoints hold) or None (the paper's), with `overrides` replacing single fields."""
    if cost is None:
        base = MPC_COSTS["paper"]
    elif isinstance(cost, MPCCost):
        base = cost
    elif isinstance(cost, str):
        if cost not in MPC_COSTS:
            raise ValueError(f"unknown MPC cost {cost!r}; valid costs are {sorted(MPC_COSTS)}")
        base = MPC_COSTS[cost]
    elif isinstance(cost, dict):
        d = {k: v for k, v in cost.items() if k != "preset"}
        base = MPCCost.make(**d)
    else:
        raise TypeError(f"cost must be a preset name, an MPCCost or a dict, got {type(cost).__name__}")
    return base.replace(**overrides) if overrides else base


@dataclass(frozen=True)
class GroupingConfig(_Config):
    """DBSCAN grouping of pedestrians and the crowd-following score (HiCrowd Sec. III-C)."""

    eps_position: float = 2.0
    """ε_p (m): neighbours are closer than this. HiCrowd: ε_p = 2."""
    eps_heading: float = math.pi / 6
    """ε_θ (rad): neighbours' headings differ by less than this (wrapped). HiCrowd: ε_θ = π/6."""
    eps_speed: float = 1.0
    """ε_v (m/s): neighbours' speeds differ by less than this. HiCrowd: ε_v = 1.0."""
    sigma_speed: float = 0.5
    """σ_v (m/s) of the speed-compatibility score s_speed. HiCrowd: σ_v = 0.5."""
    sigma_heading: float = math.pi / 12
    """σ_θ (rad) of the heading-compatibility score s_angle. HiCrowd: σ_θ = π/12."""
    static_speed: float = 0.1
    """Pedestrians slower than this (m/s) have no reliable heading; see grouping.py for their treatment."""


@dataclass(frozen=True)
class SocialConfig(_Config):
    """Thresholds of the social-navigation metrics (`crowdzoo.eval.social`; Francis et al., "Principles and
    Guidelines for Evaluating Social Robot Navigation Algorithms", ACM THRI 2025, Table 1)."""

    intimate_distance: float = 0.45
    """Hall's intimate zone (m), between body edges: E. T. Hall, "The Hidden Dimension" (1966): up to 18 in."""
    personal_distance: float = 1.2
    """Hall's personal zone (m), between body edges: Hall (1966): up to 4 ft."""
    progress_window: float = 5.0
    """Failure to progress (s): the robot gets no `progress_distance` closer to its goal for this long. Longer
    than letting one pedestrian pass (1-3 s), short against the time limits (3x the straight-line time)."""
    progress_distance: float = 0.1
    """Failure to progress (m): the least approach to the goal that counts as progress within the window."""
    yield_speed: float = 0.1
    """A pedestrian *yields* to the robot when its velocity differs by more than this (m/s) from its velocity in
    the robot-free counterfactual at some step: about a tenth of a walking speed (the mean preferred speeds of the
    synthetic and ETH-UCY test pedestrians are 0.90 and 0.95 m/s), the speed under which
    `GroupingConfig.static_speed` counts a pedestrian as standing. Without the robot the difference is exactly 0,
    so the threshold only sets how small a change counts."""


@dataclass(frozen=True)
class RewardConfig(_Config):
    """HiCrowd's reward r = r_goal + λ_d r_dist + λ_f r_follow (Sec. III-C)."""

    lambda_dist: float = 1.0
    """λ_d: weight of the goal-progress term. HiCrowd: λ_d = 1."""
    lambda_follow: float = 1.0
    """λ_f: weight of the crowd-following term. HiCrowd: λ_f = 1."""
    goal_reward: float = 10.0
    """r_goal on reaching the goal."""
    collision_penalty: float = -10.0
    """r_goal on a collision, which also ends the episode (unlike the public HiCrowd code)."""
    follow_time_weighted: bool = True
    """r_follow of a control step is the follow score times dt (s), so a decision's sum is the time spent
    following, at most 1 for 10 steps of 0.1 s, the scale of its goal progress (≤ 1 m). False sums the raw
    scores (up to 10 per decision), which then outweigh progress and arrival (`crowdzoo.envs.hicrowd`)."""
    follow_goal_compatible: bool = True
    """Scale each group's follow score by max(0, cos(θ_group − θ_goal)) (`grouping.goal_compatibility`): only a
    flow that also goes towards the goal is *compatible*. False is the score as the paper writes it, which pays
    for trailing any flow and lets a discounted learner prefer that to arriving."""


@dataclass(frozen=True)
class SACConfig(_Config):
    """SAC hyper-parameters of HiCrowd, passed to stable-baselines3."""

    gamma: float = 0.99
    """Discount. HiCrowd: γ = 0.99."""
    batch_size: int = 256
    """Minibatch size. HiCrowd: 256."""
    lr_actor: float = 3e-4
    """Actor learning rate. HiCrowd: 3e-4."""
    lr_critic: float = 1e-3
    """Critic learning rate. HiCrowd: 1e-3."""
    lr_entropy: float = 1e-3
    """Entropy-temperature learning rate. HiCrowd: 1e-3."""
    transitions: int = 100_000
    """Training transitions. HiCrowd: 100k."""


@dataclass(frozen=True)
class Config(_Config):
    """Everything together; `Config()` is the paper's setting."""

    robot: RobotConfig = field(default_factory=RobotConfig)
    world: WorldConfig = field(default_factory=WorldConfig)
    orca: OrcaConfig = field(default_factory=OrcaConfig)
    mpc: MPCConfig = field(default_factory=MPCConfig)
    grouping: GroupingConfig = field(default_factory=GroupingConfig)
    social: SocialConfig = field(default_factory=SocialConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    sac: SACConfig = field(default_factory=SACConfig)


DEFAULT = Config()
"""The paper's configuration."""

ACCEL_LIMITED_ROBOT = RobotConfig(max_accel=0.5, max_yaw_accel=3.0)
"""HiCrowd's robot with a real base's acceleration limits: 0.5 m/s² and 3 rad/s² (0 → 1 m/s in 2 s,
0 → 3.14 rad/s in about 1 s). These lie within a quarter of what the MuJoCo robot's wheels can deliver
(`crowdzoo.mujoco.constants`: 2.2 m/s², 13.3 rad/s²), the margin that lets it follow the kinematic unicycle's
steps (`benchmarks/sim2sim.py`), and near a Pioneer 3-DX's factory defaults (0.3 m/s², 1.75 rad/s²). Use it as
``DEFAULT.replace(robot=ACCEL_LIMITED_ROBOT)``."""

ROBOTS = {"paper": DEFAULT.robot, "accel-limited": ACCEL_LIMITED_ROBOT}
"""Named robots for the command line's ``--robot`` (`crowdzoo eval`, `render`, `figure`, `rollout`)."""


def with_robot(name: str, config: Config = DEFAULT) -> Config:
    """`config` with the robot named `name` (a key of `ROBOTS`)."""
    if name not in ROBOTS:
        raise ValueError(f"unknown robot {name!r}; valid robots are {sorted(ROBOTS)}")
    return config.replace(robot=ROBOTS[name])
