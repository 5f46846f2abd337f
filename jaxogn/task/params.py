"""Object-goal navigation task constants: flight area, targets, distances, actions.

Geometry (spec ``env.md``): a 2.3 x 2.3 x 2 m arena (x, y in [-1.15, 1.15] m, z in
[0.25, 2.0] m), a barrel of height 0.05 m and radius 0.02 m, risk distance
``D_risk = 4 h + r = 0.22 m``, goal threshold ``D_thr = 0.25 m`` and goal distance
``D_g = D_risk + D_thr / 2 = 0.345 m``.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxogn.sim import physics
from jaxogn.task.variants import (
    VARIANT_FIELDS,
    ObstacleParams,
    RandomisationParams,
    TargetMotionParams,
    WindParams,
    make_variant,
)
from jaxogn.validation import concrete, require, require_nonnegative, require_positive

AREA_LOW = (-1.15, -1.15, 0.25)
AREA_HIGH = (1.15, 1.15, 2.0)
#: Real-world targets of the paper's figures.
PAPER_REAL_WORLD_TARGETS = ((0.95, -0.95, 0.5), (-0.95, 0.0, 1.025), (-0.95, -0.95, 1.55))


def target_grid(
    low=AREA_LOW, high=AREA_HIGH, margin_xy=0.2, margin_bottom=0.25, margin_top=0.45
) -> np.ndarray:
    """The 24 target locations, m, shape (24, 3), in the API's index order.

    The flight area is shrunk by ``margin_xy`` in x and y and by ``margin_bottom`` /
    ``margin_top`` in z; the 3 x 3 grid of its corners and edge midpoints (centre
    left out) is placed on three levels. Each level is ordered clockwise seen from
    above (descending ``atan2(y, x)``, starting at -x), levels bottom to top.
    """
    lo = np.asarray(low, float) + [margin_xy, margin_xy, margin_bottom]
    hi = np.asarray(high, float) - [margin_xy, margin_xy, margin_top]
    xs = np.array([lo[0], (lo[0] + hi[0]) / 2, hi[0]])
    ys = np.array([lo[1], (lo[1] + hi[1]) / 2, hi[1]])
    zs = np.array([lo[2], (lo[2] + hi[2]) / 2, hi[2]])
    ring = [(x, y) for x in xs for y in ys if not (x == xs[1] and y == ys[1])]
    cx, cy = xs[1], ys[1]
    ring.sort(key=lambda p: -np.arctan2(p[1] - cy, p[0] - cx))
    return np.array([(x, y, z) for z in zs for (x, y) in ring])


@struct.dataclass
class TaskParams:
    """Task definition. Numeric fields are pytree leaves (vmap-able).

    Attributes:
        area_low, area_high: flight-area corners, m.
        start_pos: start position, m.  start_yaw: start heading, rad.
        targets: candidate target positions, m, (N, 3).
        target_height, target_radius: barrel size, m.  goal_threshold: D_thr, m.
        action_scale: physical value of a +1 action component
            (vx, vy, vz in m/s, yaw rate in rad/s).
        constrain_actions: zero velocity components that push further outside.
        episode_time: truncation time, s.
        success_threshold: pose-product threshold for success.
        success_truncates: end a successful episode as truncated instead of
            terminated (the authors' env; off by default).
        authors_reward: shape the reward as the authors' env does
            (``jaxogn.task.reward.authors_shaping``) instead of the paper's formulas.
        authors_success: the authors' success test, with the orientation factor
            ``(1 + cos e) / 2`` instead of ``1 - |e| / pi`` (same threshold).
        still_consecutive: the no-movement time restarts at every move (the authors'
            env) instead of accumulating over the episode (the spec).
        normalise_obs: observations scaled and clipped to [-1, 1] (the paper); off:
            in physical units (the authors' default, ``jaxogn.task.sensors``).
        flip_limit: |roll| or |pitch| above this ends the episode, rad.
        max_outside_steps, max_risk_steps: consecutive agent steps outside the area /
            inside the risk zone that end the episode.
        still_distance: a move shorter than this per agent step counts as no
            movement, m.  still_time: accumulated no-movement time that ends the
            episode, s.
        penalty: size of the area/risk penalty and of the failure penalty.
        success_reward: reward on success.  pose_weight: weight of r_pose.
        sensor_lambda: distance scale of the virtual target sensors, m.
        wind, target_motion, obstacles, randomisation: the task variants
            (``jaxogn.task.variants``); ``None`` (default) = off, the paper task.
    """

    area_low: tuple[float, float, float] = AREA_LOW
    area_high: tuple[float, float, float] = AREA_HIGH
    start_pos: tuple[float, float, float] = (0.0, 0.0, 1.0)
    start_yaw: float = 0.0
    targets: np.ndarray = struct.field(default_factory=lambda: target_grid().astype(np.float32))
    target_height: float = 0.05
    target_radius: float = 0.02
    goal_threshold: float = 0.25
    action_scale: tuple[float, float, float, float] = (0.5, 0.5, 0.5, float(np.deg2rad(72.0)))
    constrain_actions: bool = True
    episode_time: float = 60.0
    success_threshold: float = 0.95
    success_truncates: bool = False
    authors_reward: bool = False
    authors_success: bool = False
    still_consecutive: bool = False
    normalise_obs: bool = True
    flip_limit: float = float(np.pi / 2)
    max_outside_steps: int = 2
    max_risk_steps: int = 2
    still_distance: float = 0.003
    still_time: float = 5.0
    penalty: float = 2.0
    success_reward: float = 10.0
    pose_weight: float = 0.1
    sensor_lambda: float = 0.5
    wind: WindParams | None = None
    target_motion: TargetMotionParams | None = None
    obstacles: ObstacleParams | None = None
    randomisation: RandomisationParams | None = None

    def __post_init__(self):
        require(
            "TaskParams.targets",
            self.targets,
            lambda a: a.ndim == 2 and a.shape[0] > 0 and a.shape[1] == 3,
            "a non-empty (N, 3) array",
        )
        lo, hi = concrete(self.area_low), concrete(self.area_high)
        if lo is not None and hi is not None and not np.all(hi > lo):
            raise ValueError(
                f"TaskParams.area_high {self.area_high} must exceed area_low "
                f"{self.area_low} in every axis"
            )
        for name in (
            "target_height",
            "goal_threshold",
            "episode_time",
            "still_time",
            "sensor_lambda",
            "flip_limit",
            "success_threshold",
        ):
            require_positive(f"TaskParams.{name}", getattr(self, name))
        for name in ("target_radius", "still_distance", "penalty", "success_reward", "pose_weight"):
            require_nonnegative(f"TaskParams.{name}", getattr(self, name))
        for name in ("max_outside_steps", "max_risk_steps"):
            require(f"TaskParams.{name}", getattr(self, name), lambda a: a >= 1, ">= 1")
        for i, v in enumerate(self.action_scale):
            require_positive(f"TaskParams.action_scale[{i}]", v)

    @property
    def d_risk(self):
        """Risk distance ``4 h + r``, m."""
        return 4.0 * self.target_height + self.target_radius

    @property
    def d_goal(self):
        """Goal distance ``D_risk + D_thr / 2``, m."""
        return self.d_risk + self.goal_threshold / 2.0

    @property
    def goal_outer(self):
        """Outer radius of the goal zone ``D_g + D_thr / 2``, m."""
        return self.d_goal + self.goal_threshold / 2.0


def make_task(overrides: dict | None = None) -> TaskParams:
    """``TaskParams`` with field overrides; list values become arrays/tuples as needed
    and the variant fields accept dicts of their fields (``{}`` = the defaults).

    Raises ``TypeError`` for unknown fields and ``ValueError`` for bad values.
    """
    overrides = dict(overrides or {})
    unknown = set(overrides) - set(TaskParams.__dataclass_fields__)
    if unknown:
        raise TypeError(f"unknown task field(s): {', '.join(sorted(unknown))}")
    if "targets" in overrides:
        overrides["targets"] = (
            np.asarray(overrides["targets"], np.float32).reshape(-1, 3)
            if np.size(overrides["targets"])
            else np.zeros((0, 3), np.float32)
        )
    for name, value in overrides.items():
        if name in VARIANT_FIELDS:
            overrides[name] = make_variant(name, value)
        elif isinstance(value, list):
            overrides[name] = tuple(value)
    return TaskParams(**overrides)


def outside_area(task: TaskParams, pos) -> jnp.ndarray:
    """True when ``pos`` (3,) is outside the flight area."""
    return jnp.any(pos < jnp.asarray(task.area_low)) | jnp.any(pos > jnp.asarray(task.area_high))


def scale_to_area(task: TaskParams, pos) -> jnp.ndarray:
    """Min-max scale positions (..., 3) from the flight area to [-1, 1]."""
    lo, hi = jnp.asarray(task.area_low), jnp.asarray(task.area_high)
    return 2.0 * (pos - lo) / (hi - lo) - 1.0


#: Discrete action table over normalised components: no-op, then the lower and
#: upper limit of vx, vy, vz and yaw rate alone.
DISCRETE_ACTIONS = np.array(
    [[0.0, 0.0, 0.0, 0.0]]
    + [[sign if i == axis else 0.0 for i in range(4)] for axis in range(4) for sign in (-1.0, 1.0)],
    dtype=np.float32,
)
NUM_DISCRETE_ACTIONS = DISCRETE_ACTIONS.shape[0]


def action_to_command(task: TaskParams, action, discrete: bool) -> jnp.ndarray:
    """Policy action -> PID command (vx_body, vy_body, vz m/s, yaw rate rad/s), (4,).

    Continuous actions are clipped to [-1, 1] (non-finite components become 0);
    discrete actions index ``DISCRETE_ACTIONS``.
    """
    if discrete:
        unit = jnp.asarray(DISCRETE_ACTIONS)[jnp.clip(action, 0, NUM_DISCRETE_ACTIONS - 1)]
    else:
        unit = jnp.clip(jnp.nan_to_num(jnp.asarray(action, jnp.float32), nan=0.0), -1.0, 1.0)
    return unit * jnp.asarray(task.action_scale)


def constrain_command(task: TaskParams, command, pos, yaw) -> jnp.ndarray:
    """Zero every velocity component of ``command`` (4,) that would carry the vehicle
    at ``pos`` (3,) m, heading ``yaw`` rad, further outside the flight area, when
    ``task.constrain_actions`` (``physics.constrain_command``)."""
    return physics.constrain_command(
        task.area_low, task.area_high, task.constrain_actions, command, pos, yaw
    )
