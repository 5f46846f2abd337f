"""The Crazyflie object-goal navigation environment as pure functions (gymnax style).

    obs, state = reset(key, params)
    obs, state, reward, terminated, truncated, info = step(key, state, action, params)

One agent step holds the action for ``k`` control periods of 32 ms (16 physics steps
of 2 ms each), ``k`` drawn uniformly from ``[k_min, k_max]`` per step (the paper's
random reaction time). Under ``vmap`` a variable ``k`` costs the maximum anyway, so
the step always runs ``k_max`` periods and masks the ones past ``k`` to no-ops; on
accelerators the 16 physics steps of a period are unrolled so that XLA fuses them.

Each physics step runs the firmware PID, the motor lag and the rigid body of the
selected backend: ``analytic`` (default) or ``mjx`` (MuJoCo XLA, ``mjx_backend``). The
physics is ``jaxogn.sim.physics`` (component form), run by one of two executors
(``EnvParams.rollout``): a ``lax`` loop in plain JAX (the reference, differentiable)
or one Pallas kernel per agent step (``jaxogn.sim.pallas_kernel``); the functions
here move the state between ``SimState`` and the physics' containers (``physics.Sim``,
the same arrays).

Task variants (wind, moving targets, obstacles, domain randomisation) are fields of
``TaskParams`` (``jaxogn.task.variants``), off by default; their per-episode draws are
``EnvState.variant``. Their random numbers come from ``fold_in`` of the reset and step
keys, so the paper task's draws are unchanged.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from jaxogn import pid
from jaxogn.config import BACKENDS
from jaxogn.pid import PIDParams, PIDState, pid_reset
from jaxogn.sim import dynamics, pallas_kernel, physics
from jaxogn.sim.dynamics import RigidBody, hovering_body, quat_to_euler
from jaxogn.sim.vehicle import VehicleParams
from jaxogn.task import variants
from jaxogn.task.params import (
    NUM_DISCRETE_ACTIONS,
    TaskParams,
    action_to_command,
)
from jaxogn.task.reward import authors_shaping, reward_terms
from jaxogn.task.sensors import OBS_DIMS, observe, safe_norm
from jaxogn.validation import concrete, require_choice, require_positive

OBSERVATIONS = tuple(OBS_DIMS)
ACTION_TYPES = ("continuous", "discrete")
#: The backends each physics executor runs: the ``lax`` loop every backend, the Pallas
#: kernel the analytic one (MJX keeps its own rigid body).
ROLLOUT_BACKENDS = {"jax": BACKENDS, "pallas": ("analytic",)}
ROLLOUTS = tuple(ROLLOUT_BACKENDS)

#: Termination causes reported in ``info["cause"]``.
CAUSES = (
    "running",
    "success",
    "flipped",
    "outside",
    "risk",
    "stalled",
    "time_limit",
    "collision",
)
CAUSE = {name: i for i, name in enumerate(CAUSES)}


@struct.dataclass
class EnvParams:
    """Everything that defines the env. Numeric leaves can be changed and vmapped;
    the fields marked static select structure (shapes, branches).

    Attributes:
        vehicle, pid, task: sub-parameters.
        dt: physics step, s.
        substeps: physics steps per control period (static; 16 x 2 ms = 32 ms).
        k_min, k_max: control periods an action is held, drawn uniformly (static).
        backend: 'analytic' or 'mjx' (static).
        observation: 'ts' (sensors, default), 'tc' (target coordinates) or 'base'.
        action_type: 'continuous' ([-1, 1]^4) or 'discrete' (9 actions) (static).
        unroll: unroll the physics steps of a control period (static). ``None``
            (default) unrolls on accelerators, where XLA then fuses them into few
            kernels, and loops on the CPU, where the loop compiles ~5x faster and
            runs ~2.5x faster (measured on a 2-core CPU, 1 024 envs).
        unroll_periods: also unroll the ``k_max`` control periods of an agent step
            (static; straight-line code for the whole step, no while loop).
        rollout: the executor of the physics (static): 'jax' (default; a ``lax``
            loop, differentiable) or 'pallas' (one Pallas kernel per agent step,
            ``jaxogn.sim.pallas_kernel``; analytic backend, every task variant, no
            gradients).
    """

    vehicle: VehicleParams = VehicleParams()
    pid: PIDParams = PIDParams()
    task: TaskParams = struct.field(default_factory=TaskParams)
    dt: float = 0.002
    substeps: int = struct.field(pytree_node=False, default=16)
    k_min: int = struct.field(pytree_node=False, default=5)
    k_max: int = struct.field(pytree_node=False, default=7)
    backend: str = struct.field(pytree_node=False, default="analytic")
    observation: str = struct.field(pytree_node=False, default="ts")
    action_type: str = struct.field(pytree_node=False, default="continuous")
    unroll: bool | None = struct.field(pytree_node=False, default=None)
    unroll_periods: bool = struct.field(pytree_node=False, default=False)
    rollout: str = struct.field(pytree_node=False, default="jax")

    def __post_init__(self):
        require_positive("EnvParams.dt", self.dt)
        for name in ("substeps", "k_min", "k_max"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ValueError(f"EnvParams.{name} must be an int >= 1, got {value!r}")
        if self.k_max < self.k_min:
            raise ValueError(f"EnvParams.k_max ({self.k_max}) must be >= k_min ({self.k_min})")
        require_choice("backend", self.backend, BACKENDS)
        require_choice("observation", self.observation, OBSERVATIONS)
        require_choice("action_type", self.action_type, ACTION_TYPES)
        require_choice("rollout", self.rollout, ROLLOUTS)
        if self.backend not in ROLLOUT_BACKENDS[self.rollout]:
            needs = " or ".join(map(repr, ROLLOUT_BACKENDS[self.rollout]))
            raise ValueError(
                f"rollout {self.rollout!r} needs backend {needs}, got {self.backend!r}"
            )
        rand = self.task.randomisation
        latency = None if rand is None else concrete(rand.latency)
        if latency is not None and latency[1] >= self.k_min:
            raise ValueError(
                f"RandomisationParams.latency {self.task.randomisation.latency} must stay "
                f"below k_min ({self.k_min}) control periods"
            )

    @property
    def discrete(self) -> bool:
        return self.action_type == "discrete"

    @property
    def obs_dim(self) -> int:
        """Observation size: the kind's, plus the ranger deck with obstacles."""
        ranger = variants.RANGER_DIM if self.task.obstacles is not None else 0
        return OBS_DIMS[self.observation] + ranger

    @property
    def action_dim(self) -> int:
        """Continuous action size, or the number of discrete actions."""
        return NUM_DISCRETE_ACTIONS if self.discrete else 4

    @property
    def control_period(self):
        """Seconds per control period (32 ms by default)."""
        return self.substeps * self.dt


@struct.dataclass
class SimState:
    """Physical state: rigid body, lagged motor thrusts (4,) N, controller memory."""

    body: RigidBody
    motor: jnp.ndarray
    pid: PIDState


@struct.dataclass
class EnvState:
    """Full env state of one episode.

    Attributes:
        sim: physical state.  target: current target position (3,) m.
        target_index: int32 (the target the episode started with).
        time: simulated time, s.  steps: agent steps taken.
        outside_count, risk_count: consecutive agent steps outside / in the risk zone.
        still_time: accumulated no-movement time outside the goal zone, s.
        variant: per-episode draws of the task variants (empty for the paper task).
    """

    sim: SimState
    target: jnp.ndarray
    target_index: jnp.ndarray
    time: jnp.ndarray
    steps: jnp.ndarray
    outside_count: jnp.ndarray
    risk_count: jnp.ndarray
    still_time: jnp.ndarray
    variant: variants.VariantState = variants.VariantState()


def sim_of(sim: SimState) -> physics.Sim:
    """The component form's container of the same arrays."""
    return physics.Sim(
        body=dynamics.body_of(sim.body), motor=sim.motor, pid=pid.controller_of(sim.pid)
    )


def sim_state_of(sim: physics.Sim) -> SimState:
    """Inverse of ``sim_of``."""
    return SimState(
        body=dynamics.rigid_body_of(sim.body), motor=sim.motor, pid=pid.pid_state_of(sim.pid)
    )


def physics_params(params: EnvParams) -> physics.Params:
    """What the physics reads of ``params``."""
    task = params.task
    return physics.Params(
        vehicle=params.vehicle,
        pid=params.pid,
        dt=params.dt,
        area_low=task.area_low,
        area_high=task.area_high,
        constrain=task.constrain_actions,
    )


def schedule(params: EnvParams) -> physics.Schedule:
    """The static loop structure of an agent step (``EnvParams.unroll`` resolved)."""
    unroll = jax.default_backend() != "cpu" if params.unroll is None else params.unroll
    return physics.Schedule(
        params.substeps, params.k_min, params.k_max, unroll, params.unroll_periods
    )


def _mjx_rigid_step(vehicle, body: physics.Body, thrust, dt, wind=None) -> physics.Body:
    """``mjx_backend.mjx_step`` with ``physics.rigid_body_step``'s signature."""
    from jaxogn.sim.mjx_backend import mjx_step

    return dynamics.body_of(mjx_step(vehicle, dynamics.rigid_body_of(body), thrust, dt, wind))


def _rigid_body_step(params: EnvParams):
    return _mjx_rigid_step if params.backend == "mjx" else physics.rigid_body_step


def physics_step(params: EnvParams, sim: SimState, command, wind=None) -> SimState:
    """One 2 ms physics step: PID tick, motor lag, rigid-body integration in ``wind``
    (3,) world m/s (``None``: still air)."""
    new = physics.physics_step(
        physics_params(params), sim_of(sim), command, wind, _rigid_body_step(params)
    )
    return sim_state_of(new)


def control_period(params: EnvParams, sim: SimState, command, wind=None) -> SimState:
    """One 32 ms control period: the area constraint, then ``substeps`` physics steps
    with the (constrained) command held (unrolled or looped, see ``EnvParams.unroll``)."""
    new = physics.control_period(
        physics_params(params),
        sim_of(sim),
        command,
        params.substeps,
        schedule(params).unroll,
        wind,
        _rigid_body_step(params),
    )
    return sim_state_of(new)


def hold_action(
    params: EnvParams, sim: SimState, command, k, wind=None, latency=None, previous=None
) -> SimState:
    """Hold ``command`` (4,) for ``k`` control periods (``k_max`` run, the rest masked)
    with the executor of ``params.rollout``.

    Args:
        sim: state of one env (the Pallas executor also takes leaves of a leading
            batch shape B, with ``command`` B + (4,) and ``k`` of B).
        k: int32, control periods (``k_min <= k <= k_max``).
        wind: (3,) world m/s the drag sees (``None``: still air).
        latency, previous: with a latency (int32 control periods), ``previous`` (4,)
            is held for the first ``latency`` periods (``None``: no latency).
    """
    args = (physics_params(params), schedule(params), sim_of(sim), command, k, wind)
    if params.rollout == "pallas":
        return sim_state_of(pallas_kernel.hold_action(*args, latency, previous))
    new = physics.hold_action(*args, latency, previous, _rigid_body_step(params))
    return sim_state_of(new)


def initial_sim(params: EnvParams) -> SimState:
    """The vehicle hovering at the start pose with a fresh controller."""
    body = hovering_body(jnp.asarray(params.task.start_pos), params.task.start_yaw)
    hover = params.vehicle.mass * params.vehicle.gravity / 4.0
    return SimState(
        body=body, motor=jnp.full(4, hover, jnp.float32), pid=pid_reset(params.pid, body)
    )


def episode_params(params: EnvParams, variant: variants.VariantState) -> EnvParams:
    """``params`` with the episode's randomised vehicle, if any."""
    if variant.vehicle is None:
        return params
    return params.replace(vehicle=variant.vehicle.applied_to(params.vehicle))


def observation(params: EnvParams, state: EnvState, key=None) -> jnp.ndarray:
    """The agent's observation of ``state`` (``params.obs_dim``,): the kind's, then the
    ranger deck (obstacles), plus the sensor noise (randomisation, from ``key``)."""
    body, variant = state.sim.body, state.variant
    obs = observe(params.task, body, state.target, params.observation)
    if variant.obstacles is not None:
        yaw = quat_to_euler(body.quat)[2]
        ranger = variants.ranger_observation(params.task, variant.obstacles, body.pos, yaw)
        obs = jnp.concatenate([obs, ranger])
    if variant.noise_std is not None:
        obs = obs + variant.noise_std * jax.random.normal(key, obs.shape)
        normalised = jnp.asarray(params.task.normalise_obs, bool)
        obs = jnp.where(normalised, jnp.clip(obs, -1.0, 1.0), obs)
    return obs


def reset_to_target(key, target_index, params: EnvParams | None = None):
    """Start an episode with target ``params.task.targets[target_index]``: (obs, state).

    Key first, as ``reset`` and ``step`` (gymnax's order). ``key`` draws the task
    variants' episode (obstacles, wind, ...); it may be ``None`` for the paper task,
    which draws nothing. The former order ``reset_to_target(params, target_index,
    key=None)`` is still accepted (told apart by the ``EnvParams`` in front).
    """
    if isinstance(key, EnvParams):
        key, params = params, key
    task = params.task
    if key is None and any(getattr(task, f) is not None for f in variants.VARIANT_FIELDS):
        raise ValueError("reset_to_target needs a key when a task variant is on")
    target_index = jnp.asarray(target_index, jnp.int32)
    target = jnp.asarray(task.targets, jnp.float32)[target_index]
    start = jnp.asarray(task.start_pos, jnp.float32)
    variant = variants.draw_variants(key, task, params.vehicle, start, target)
    sim = initial_sim(episode_params(params, variant))
    zero_i, zero_f = jnp.zeros((), jnp.int32), jnp.zeros((), jnp.float32)
    state = EnvState(
        sim=sim,
        target=target,
        target_index=target_index,
        time=zero_f,
        steps=zero_i,
        outside_count=zero_i,
        risk_count=zero_i,
        still_time=zero_f,
        variant=variant,
    )
    obs_key = None if key is None else jax.random.fold_in(key, 1)
    return observation(params, state, obs_key), state


def reset(key, params: EnvParams) -> tuple[jnp.ndarray, EnvState]:
    """Start an episode with a target drawn uniformly from ``params.task.targets``."""
    n = jnp.asarray(params.task.targets).shape[0]
    return reset_to_target(jax.random.fold_in(key, 1), jax.random.randint(key, (), 0, n), params)


def draw_periods(key, params: EnvParams):
    """Random reaction time: control periods to hold the next action, int32."""
    return jax.random.randint(key, (), params.k_min, params.k_max + 1)


def step(key, state: EnvState, action, params: EnvParams):
    """One agent step.

    Args:
        key: PRNG key (draws the reaction time; ``fold_in`` 1 and 2 of it the gusts
            and the sensor noise of the variants).
        state: current episode state.
        action: (4,) float in [-1, 1] (continuous) or an int in [0, 9) (discrete).
        params: env params.

    Returns:
        (obs, state, reward, terminated, truncated, info). ``info`` holds every reward
        term, the zone flags, ``cause`` (index into ``CAUSES``), ``periods`` (k),
        ``dt_step`` (s), ``position`` (3,), ``yaw``, ``distance`` and ``target`` (3,),
        the current target position.
    """
    task = params.task
    k = draw_periods(key, params)
    dt_step = k.astype(jnp.float32) * params.control_period
    command = action_to_command(task, action, params.discrete)
    prev_pos = state.sim.body.pos
    variant = state.variant
    sim = hold_action(
        episode_params(params, variant),
        state.sim,
        command,
        k,
        wind=variants.air_wind(variant),
        latency=variant.latency,
        previous=variant.command,
    )
    variant, target = variants.advance_variants(
        jax.random.fold_in(key, 1), task, variant, state.target, command, dt_step
    )
    roll, pitch, yaw = quat_to_euler(sim.body.quat)
    terms = reward_terms(task, prev_pos, sim.body.pos, yaw, target, dt_step)

    outside_count = jnp.where(terms["outside"], state.outside_count + 1, 0)
    risk_count = jnp.where(terms["in_risk"], state.risk_count + 1, 0)
    moved = safe_norm(sim.body.pos - prev_pos)
    still = (moved < task.still_distance) & ~terms["in_goal"]
    kept = jnp.where(jnp.asarray(task.still_consecutive, bool), 0.0, state.still_time)
    still_time = jnp.where(still, state.still_time + dt_step, kept)
    time = state.time + dt_step

    failures = jnp.stack(
        [
            (jnp.abs(roll) > task.flip_limit) | (jnp.abs(pitch) > task.flip_limit),
            outside_count >= task.max_outside_steps,
            risk_count >= task.max_risk_steps,
            still_time >= task.still_time,
        ]
    )
    failed = jnp.any(failures)
    collided = (
        jnp.bool_(False)
        if variant.obstacles is None
        else variants.collides(task, variant.obstacles, sim.body.pos)
    )
    failed_cause = jnp.where(
        jnp.any(failures), CAUSE["flipped"] + jnp.argmax(failures), CAUSE["collision"]
    )
    failed = failed | collided
    success = terms["goal_pose"] & ~failed
    time_up = time >= task.episode_time
    truncates_on_success = jnp.asarray(task.success_truncates, bool)
    terminated = failed | (success & ~truncates_on_success)
    truncated = ~terminated & (time_up | success)
    cause = jnp.where(
        failed,
        failed_cause,
        jnp.where(
            success, CAUSE["success"], jnp.where(time_up, CAUSE["time_limit"], CAUSE["running"])
        ),
    )
    r_fail = -task.penalty * failed.astype(jnp.float32)
    r_success = task.success_reward * success.astype(jnp.float32)
    paper = terms["r_vel"] + task.pose_weight * terms["r_pose"] + terms["r_penalty"]
    authors = authors_shaping(task, terms, safe_norm(target - prev_pos), moved, still)
    shaping = jnp.where(jnp.asarray(task.authors_reward, bool), authors, paper)
    reward = shaping + r_fail + r_success

    new_state = EnvState(
        sim=sim,
        target=target,
        target_index=state.target_index,
        time=time,
        steps=state.steps + 1,
        outside_count=outside_count,
        risk_count=risk_count,
        still_time=still_time,
        variant=variant,
    )
    obs = observation(params, new_state, jax.random.fold_in(key, 2))
    info = dict(
        terms,
        r_fail=r_fail,
        r_success=r_success,
        success=success,
        cause=cause,
        periods=k,
        dt_step=dt_step,
        position=sim.body.pos,
        yaw=yaw,
        target=target,
    )
    return obs, new_state, reward, terminated, truncated, info


def make(**overrides: Any) -> EnvParams:
    """``EnvParams`` with keyword overrides (``task``/``vehicle``/``pid`` accept dicts)."""
    for name, cls in (("task", TaskParams), ("vehicle", VehicleParams), ("pid", PIDParams)):
        if isinstance(overrides.get(name), dict):
            overrides[name] = cls(**overrides[name])
    return EnvParams(**overrides)
