"""Task variants: wind, moving targets, obstacles and domain randomisation.

The paper closes with "future work ... in large-scale dynamic scenarios including the
presence of wind, obstacles, and moving targets". Each variant is an optional field of
``TaskParams`` (``None`` = off, the paper task); its numeric fields are pytree leaves
(vmappable per env), the fields marked static select shapes. Per-episode draws live
in ``VariantState`` (``EnvState.variant``), whose fields are ``None`` for variants
that are off, so the paper task's state, keys and programs are unchanged.

The ``--task`` presets (``jaxogn.config.TASK_PRESETS``) turn one variant on at its
defaults. The variant fields:

* **Wind** (``WindParams``): a per-episode constant horizontal wind of speed
  ``speed`` (uniform range, m/s) from a uniform direction, plus a gust on each world
  axis, a first-order Gauss-Markov process of stationary std ``gust_std`` (m/s) and
  correlation time ``gust_tau`` (s), sampled exactly at the agent steps and held
  within one (``g' = a g + gust_std sqrt(1 - a^2) xi``, ``a = exp(-dt_step / tau)``).
  It acts through the drag model: the drag sees the air-relative velocity
  ``v - wind`` (``dynamics.drag_force``), on both backends.
* **Moving target** (``TargetMotionParams``): the target moves horizontally at a
  per-episode speed (uniform range, m/s) in a uniform direction, bouncing
  (specular reflection) inside the box ``low..high`` (x, y, m); its height is kept.
  Sensors, reward and success use the current target position. Evaluation keeps the
  24 start poses (the targets are where the motion starts).
* **Obstacles** (``ObstacleParams``): ``count`` (static) floor-to-ceiling vertical
  cylinders per episode, radius uniform in ``radius`` (m), centres uniform in the
  flight area, each the first of ``candidates`` (static) draws that keeps
  ``clearance`` (m) of free horizontal space between its surface and the start and
  the target; one without such a draw is parked 1 km away (off). Touching one (the
  vehicle centre closer than ``vehicle_radius`` to its surface) ends the episode as
  a failure (``collision``) with the failure penalty. The observation gains a
  Multi-ranger deck: 5 time-of-flight distances (front, back, left, right, up)
  along the yaw-rotated level body axes, against the cylinders, the flight-area
  walls and its ceiling, capped at ``ranger_range`` (4 m, the deck's VL53L1x) and
  reported as ``2 d / ranger_range - 1``.
* **Domain randomisation** (``RandomisationParams``): per-episode scale factors of the
  vehicle's mass, ``thrust_max``, ``motor_tau`` and drag coefficients, a Gaussian
  sensor noise of std drawn in ``sensor_noise`` (observation units, added to every
  component before the clip) and an action latency of ``latency`` control periods
  (integers, uniform): for the first ``latency`` periods of an agent step the
  previous command is held. Zero-width ranges (scale 1, noise 0, latency 0) are the
  paper task, exactly.

Wind and randomisation change the physics: the episode's wind, randomised vehicle and
latency reach both executors of ``jaxogn.sim.physics`` (the Pallas kernel takes them
as per-lane inputs). The state holds only what is drawn (``VehicleDraw``: mass, thrust,
motor lag, drag); the vehicle's other parameters stay constants of the program.
Moving targets and obstacles act outside the physics.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxogn.sim.vehicle import VehicleParams
from jaxogn.validation import concrete, require, require_nonnegative, require_positive

#: Ranger directions in the yaw-aligned level frame: front, back, left, right, up.
RANGER_NAMES = ("front", "back", "left", "right", "up")
RANGER_DIM = len(RANGER_NAMES)
#: Where an obstacle without a valid placement is parked (x, y), m.
PARKED = 1000.0


def _require_range(name: str, value, lower_ok) -> None:
    """``value`` is (low, high) with ``low <= high`` and ``lower_ok(low)`` (elementwise
    for batched leaves)."""

    def pair(a):
        return a.ndim >= 1 and a.shape[0] == 2  # (2,) or batched (2, ...)

    require(name, value, pair, "a (low, high) pair")
    arr = concrete(value)
    if arr is not None and pair(arr):
        require(name, value, lambda a: (a[0] <= a[1]) & lower_ok(a[0]), _RANGE_WHAT[lower_ok])


def _positive(a):
    return a > 0


def _nonnegative(a):
    return a >= 0


_RANGE_WHAT = {_positive: "a range 0 < low <= high", _nonnegative: "a range 0 <= low <= high"}


@struct.dataclass
class WindParams:
    """Per-episode wind (defaults: the ``wind`` preset, a moderate breeze).

    Attributes:
        speed: (low, high) of the constant horizontal wind speed, m/s.
        gust_std: stationary std of the gust on each world axis, m/s.
        gust_tau: gust correlation time, s.
    """

    speed: tuple[float, float] = (0.2, 0.5)
    gust_std: float = 0.1
    gust_tau: float = 1.0

    def __post_init__(self):
        _require_range("WindParams.speed", self.speed, _nonnegative)
        require_nonnegative("WindParams.gust_std", self.gust_std)
        require_positive("WindParams.gust_tau", self.gust_tau)


@struct.dataclass
class TargetMotionParams:
    """A target bouncing inside a box (defaults: the ``moving-target`` preset).

    Attributes:
        speed: (low, high) of the horizontal target speed, m/s.
        low, high: (x, y) corners of the box it bounces in, m (default: the corners
            of the 24-target grid).
    """

    speed: tuple[float, float] = (0.05, 0.15)
    low: tuple[float, float] = (-0.95, -0.95)
    high: tuple[float, float] = (0.95, 0.95)

    def __post_init__(self):
        _require_range("TargetMotionParams.speed", self.speed, _nonnegative)
        lo, hi = concrete(self.low), concrete(self.high)
        if lo is not None and hi is not None and not np.all(hi > lo):
            raise ValueError(
                f"TargetMotionParams.high {self.high} must exceed low {self.low} in x and y"
            )


@struct.dataclass
class ObstacleParams:
    """Vertical cylinders per episode (defaults: the ``obstacles`` preset).

    Attributes:
        count: cylinders per episode (static).
        radius: (low, high) of the cylinder radius, m.
        clearance: free horizontal space kept between a cylinder and the start and the
            target, m.
        vehicle_radius: collision radius of the vehicle, m (rotor tip ~0.07 m).
        ranger_range: Multi-ranger maximum range, m.
        candidates: placement draws per cylinder (static).
    """

    count: int = struct.field(pytree_node=False, default=3)
    radius: tuple[float, float] = (0.05, 0.15)
    clearance: float = 0.3
    vehicle_radius: float = 0.07
    ranger_range: float = 4.0
    candidates: int = struct.field(pytree_node=False, default=16)

    def __post_init__(self):
        for name in ("count", "candidates"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ValueError(f"ObstacleParams.{name} must be an int >= 1, got {value!r}")
        _require_range("ObstacleParams.radius", self.radius, _positive)
        require_nonnegative("ObstacleParams.clearance", self.clearance)
        require_nonnegative("ObstacleParams.vehicle_radius", self.vehicle_radius)
        require_positive("ObstacleParams.ranger_range", self.ranger_range)


@struct.dataclass
class RandomisationParams:
    """Per-episode domain randomisation (defaults: the ``randomised`` preset).

    Attributes:
        mass, thrust, motor_tau, drag: (low, high) scale factors of
            ``VehicleParams.mass``, ``thrust_max``, ``motor_tau`` and ``drag``.
        sensor_noise: (low, high) of the observation noise std (observation units).
        latency: (low, high) action latency, control periods (integers).
    """

    mass: tuple[float, float] = (0.9, 1.1)
    thrust: tuple[float, float] = (0.9, 1.1)
    motor_tau: tuple[float, float] = (0.75, 1.5)
    drag: tuple[float, float] = (0.5, 1.5)
    sensor_noise: tuple[float, float] = (0.0, 0.02)
    latency: tuple[int, int] = (0, 2)

    def __post_init__(self):
        for name in ("mass", "thrust", "motor_tau", "drag"):
            _require_range(f"RandomisationParams.{name}", getattr(self, name), _positive)
        _require_range("RandomisationParams.sensor_noise", self.sensor_noise, _nonnegative)
        _require_range("RandomisationParams.latency", self.latency, _nonnegative)
        require(
            "RandomisationParams.latency",
            self.latency,
            lambda a: a == np.round(a),
            "whole control periods",
        )


#: Variant fields of ``TaskParams`` and their parameter classes.
VARIANT_FIELDS = {
    "wind": WindParams,
    "target_motion": TargetMotionParams,
    "obstacles": ObstacleParams,
    "randomisation": RandomisationParams,
}


@struct.dataclass
class VehicleDraw:
    """An episode's randomised vehicle parameters; the rest stay the nominal
    ``VehicleParams``' (constants of the program, not state).

    Attributes:
        mass: kg.  thrust_max: N.  motor_tau: s.  drag: N/(m/s), (3,).
    """

    mass: jnp.ndarray
    thrust_max: jnp.ndarray
    motor_tau: jnp.ndarray
    drag: jnp.ndarray

    def applied_to(self, nominal: VehicleParams) -> VehicleParams:
        """``nominal`` with these draws."""
        return nominal.replace(
            mass=self.mass, thrust_max=self.thrust_max, motor_tau=self.motor_tau, drag=self.drag
        )


@struct.dataclass
class VariantState:
    """Per-episode draws of the variants that are on (``None`` fields otherwise).

    Attributes:
        wind: constant wind, world frame, m/s, (3,).  gust: current gust, m/s, (3,).
        target_velocity: world target velocity, m/s, (3,) (z = 0).
        obstacles: cylinders as rows (x, y, radius), m, (count, 3).
        vehicle: the episode's randomised vehicle parameters (``VehicleDraw``).
        noise_std: observation noise std.  latency: int32 control periods.
        command: the last PID command (4,) (held during the latency).
    """

    wind: jnp.ndarray | None = None
    gust: jnp.ndarray | None = None
    target_velocity: jnp.ndarray | None = None
    obstacles: jnp.ndarray | None = None
    vehicle: VehicleDraw | None = None
    noise_std: jnp.ndarray | None = None
    latency: jnp.ndarray | None = None
    command: jnp.ndarray | None = None


def _uniform(key, bounds, shape=()):
    lo, hi = jnp.asarray(bounds[0], jnp.float32), jnp.asarray(bounds[1], jnp.float32)
    return lo + (hi - lo) * jax.random.uniform(key, shape)


def _heading(key, speed):
    """A horizontal vector (3,) of length ``speed`` in a uniform direction."""
    angle = jax.random.uniform(key, (), minval=0.0, maxval=2.0 * jnp.pi)
    return speed * jnp.stack([jnp.cos(angle), jnp.sin(angle), jnp.zeros(())])


def draw_variants(key, task, vehicle: VehicleParams, start, target) -> VariantState:
    """The per-episode draws of every variant of ``task`` that is on.

    Args:
        key: PRNG key (unused when no variant is on).  task: ``TaskParams``.
        vehicle: the nominal vehicle.  start, target: (3,) positions, m.
    """
    keys = jax.random.split(key, 4) if key is not None else None
    out = {}
    if task.wind is not None:
        k_speed, k_dir, k_gust = jax.random.split(keys[0], 3)
        out["wind"] = _heading(k_dir, _uniform(k_speed, task.wind.speed))
        out["gust"] = task.wind.gust_std * jax.random.normal(k_gust, (3,))
    if task.target_motion is not None:
        k_speed, k_dir = jax.random.split(keys[1])
        out["target_velocity"] = _heading(k_dir, _uniform(k_speed, task.target_motion.speed))
    if task.obstacles is not None:
        out["obstacles"] = place_obstacles(keys[2], task.obstacles, task, start, target)
    if task.randomisation is not None:
        r = task.randomisation
        k = jax.random.split(keys[3], 6)
        out["vehicle"] = VehicleDraw(
            mass=vehicle.mass * _uniform(k[0], r.mass),
            thrust_max=vehicle.thrust_max * _uniform(k[1], r.thrust),
            motor_tau=vehicle.motor_tau * _uniform(k[2], r.motor_tau),
            drag=jnp.asarray(vehicle.drag, jnp.float32) * _uniform(k[3], r.drag),
        )
        out["noise_std"] = _uniform(k[4], r.sensor_noise)
        lat = jnp.asarray(r.latency, jnp.int32)
        out["latency"] = jax.random.randint(k[5], (), lat[0], lat[1] + 1)
        out["command"] = jnp.zeros(4, jnp.float32)
    return VariantState(**out)


def place_obstacles(key, obstacles: ObstacleParams, task, start, target) -> jnp.ndarray:
    """Cylinders (count, 3) as (x, y, radius) rows, m (see ``ObstacleParams``)."""
    n, m = obstacles.count, obstacles.candidates
    k_r, k_xy = jax.random.split(key)
    radius = _uniform(k_r, obstacles.radius, (n, 1))
    lo = jnp.asarray(task.area_low, jnp.float32)[:2] + radius
    hi = jnp.asarray(task.area_high, jnp.float32)[:2] - radius
    centres = lo[:, None] + (hi - lo)[:, None] * jax.random.uniform(k_xy, (n, m, 2))
    gap = radius + obstacles.clearance
    free = (jnp.linalg.norm(centres - start[:2], axis=-1) > gap) & (
        jnp.linalg.norm(centres - target[:2], axis=-1) > gap
    )
    first = jnp.argmax(free, axis=1)
    chosen = jnp.take_along_axis(centres, first[:, None, None], axis=1)[:, 0]
    chosen = jnp.where(jnp.any(free, axis=1)[:, None], chosen, PARKED)
    return jnp.concatenate([chosen, radius], axis=1)


def air_wind(variant: VariantState):
    """The wind the drag sees during the next agent step, world m/s (3,), or None."""
    return None if variant.wind is None else variant.wind + variant.gust


def advance_variants(key, task, variant: VariantState, target, command, dt_step):
    """Advance the per-episode processes by one agent step of ``dt_step`` s.

    Returns:
        (variant state, target position (3,) m): the gust's next sample, the bounced
        target and, under randomisation, ``command`` remembered for the latency.
    """
    if variant.gust is not None:
        a = jnp.exp(-dt_step / task.wind.gust_tau)
        noise = jax.random.normal(key, (3,))
        variant = variant.replace(
            gust=a * variant.gust + task.wind.gust_std * jnp.sqrt(1.0 - a * a) * noise
        )
    if variant.target_velocity is not None:
        target, velocity = bounce(task.target_motion, target, variant.target_velocity, dt_step)
        variant = variant.replace(target_velocity=velocity)
    if variant.command is not None:
        variant = variant.replace(command=command)
    return variant, target


def bounce(motion: TargetMotionParams, target, velocity, dt):
    """Move ``target`` (3,) m at ``velocity`` (3,) m/s for ``dt`` s, reflecting off the
    box walls (x, y). Returns (position, velocity)."""
    lo = jnp.concatenate([jnp.asarray(motion.low, jnp.float32), jnp.full(1, -jnp.inf)])
    hi = jnp.concatenate([jnp.asarray(motion.high, jnp.float32), jnp.full(1, jnp.inf)])
    pos = target + dt * velocity
    above, below = pos > hi, pos < lo
    pos = jnp.where(above, 2.0 * hi - pos, jnp.where(below, 2.0 * lo - pos, pos))
    return pos, jnp.where(above | below, -velocity, velocity)


def ranger_distances(task, obstacles: jnp.ndarray, pos, yaw) -> jnp.ndarray:
    """Multi-ranger readings (5,) m: front, back, left, right, up (``RANGER_NAMES``).

    Horizontal rays along the yaw-rotated body axes hit the cylinders (rows x, y,
    radius of ``obstacles``) or the flight-area walls; the up ray hits the ceiling.
    A ray that starts inside a cylinder or beyond a wall reads 0; every reading is
    capped at ``task.obstacles.ranger_range``.
    """
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    dirs = jnp.stack(
        [jnp.stack([c, s]), jnp.stack([-c, -s]), jnp.stack([-s, c]), jnp.stack([s, -c])]
    )
    lo = jnp.asarray(task.area_low, jnp.float32)
    hi = jnp.asarray(task.area_high, jnp.float32)
    p = pos[:2]
    # Walls: per axis the distance to the wall the ray points at.
    safe = jnp.where(dirs == 0.0, 1.0, dirs)
    to_wall = jnp.where(
        dirs > 0, (hi[:2] - p) / safe, jnp.where(dirs < 0, (lo[:2] - p) / safe, jnp.inf)
    )
    walls = jnp.maximum(jnp.min(to_wall, axis=1), 0.0)
    # Cylinders: |p + t d - c| = r, nearest t >= 0 (rays are unit, horizontal).
    f = p - obstacles[:, :2]  # (n, 2)
    b = dirs @ f.T  # (4, n)
    cc = jnp.sum(f * f, axis=1) - obstacles[:, 2] ** 2  # (n,)
    disc = b * b - cc
    hit = -b - jnp.sqrt(jnp.maximum(disc, 0.0))
    t = jnp.where(cc <= 0.0, 0.0, jnp.where((disc >= 0.0) & (hit >= 0.0), hit, jnp.inf))
    horizontal = jnp.minimum(walls, jnp.min(t, axis=1))
    up = jnp.maximum(hi[2] - pos[2], 0.0)
    return jnp.minimum(jnp.concatenate([horizontal, up[None]]), task.obstacles.ranger_range)


def ranger_observation(task, obstacles, pos, yaw) -> jnp.ndarray:
    """The ranger readings as observation components in [-1, 1], (5,)."""
    return 2.0 * ranger_distances(task, obstacles, pos, yaw) / task.obstacles.ranger_range - 1.0


def collides(task, obstacles: jnp.ndarray, pos) -> jnp.ndarray:
    """True when the vehicle at ``pos`` (3,) touches a cylinder (bool scalar)."""
    gap = jnp.linalg.norm(pos[:2] - obstacles[:, :2], axis=-1) - obstacles[:, 2]
    return jnp.any(gap < task.obstacles.vehicle_radius)


def make_variant(name: str, value):
    """A variant field of ``TaskParams`` from a dict (lists become tuples), or as is."""
    if not isinstance(value, dict):
        return value
    cls = VARIANT_FIELDS[name]
    unknown = set(value) - set(cls.__dataclass_fields__)
    if unknown:
        raise TypeError(f"unknown {name} field(s): {', '.join(sorted(unknown))}")
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in value.items()})
