"""The MuJoCo XLA (MJX) rigid-body backend: the same vehicle as ``dynamics`` on MuJoCo.

The vehicle is one free body with four thrust actuators on sites at the motor
positions (``jaxogn/sim/assets/crazyflie.xml``, written by ``crazyflie_mjcf`` from
``VehicleParams`` so that both backends describe one vehicle). Each actuator's gear
``(0, 0, 1, 0, 0, spin * yaw_coeff)`` turns its control, the motor thrust in N, into
a force along the body z axis at the motor and the propeller's reaction torque about
it (``vehicle.MOTOR_SPIN`` gives the sign).

State mapping: the free joint's ``qpos = (pos, quat wxyz)`` and ``qvel = (world linear
velocity, body angular velocity)`` are exactly ``dynamics.RigidBody``.

``mjx_step`` is pure and jit/vmap-safe. The MJX model is built once per process from
the shipped MJCF and every step writes the (possibly traced) vehicle params into it
with ``.replace``: ``body_mass``, ``body_subtreemass``, ``body_inertia``, the motor
``site_pos``, the actuator gear, gravity and the timestep. Of the fields MuJoCo's
compiler derives from mass and inertia, the smooth dynamics that ``mjx.step`` runs
here read ``body_mass`` and ``body_inertia`` (com_pos, crb, rne) and
``body_subtreemass`` (subtree velocities); the inverse weights (``body_invweight0``,
``dof_invweight0``) are read only by constraint rows, which this model disables, and
``actuator_acc0`` only by muscle actuators, which it has none of.

Not native MJCF: the linear drag (body-frame coefficients) is applied as a world-frame
force at the centre of mass through ``xfrc_applied``, computed from the state at the
start of the step with ``dynamics.drag_force``, as the analytic backend does. The
model has no floor and disables contacts, constraints, springs/dampers and Euler
damping, so a step is only the smooth dynamics and the semi-implicit Euler update;
the sparse mass-matrix path (``jacobian="sparse"``) avoids a batched Cholesky, which
XLA runs serially on the CPU.

Cost: MJX's general articulated-body pipeline (kinematics, composite inertia,
transmission Jacobians, ~120 fused kernels per step) does far more work than the
closed-form Newton-Euler of ``dynamics.analytic_step`` for one rigid body, so the
analytic backend is the one to train with; this one cross-checks it against MuJoCo and
is the starting point for anything the closed form cannot do (contacts, a floor,
payloads, other bodies).
"""

from __future__ import annotations

import contextlib
import functools
import io
from importlib import resources

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from jaxogn.sim.dynamics import RigidBody, drag_force
from jaxogn.sim.vehicle import MOTOR_SPIN, VehicleParams, motor_positions
from jaxogn.validation import concrete

# mujoco.mjx prints a notice when the optional warp backend is absent; we use MJX's
# JAX implementation only, so the notice is noise.
with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx

#: The shipped model of the default vehicle (package data).
ASSET = "crazyflie.xml"
#: Body id of the vehicle in the model (0 is the world).
BODY = 1
#: Physics timestep written into the shipped model, s (each step overrides it).
DEFAULT_DT = 0.002

_PROP_RADIUS = 0.0225
_FRONT = "0.8 0.1 0.1 0.6"
_BACK = "0.1 0.1 0.1 0.6"


def _num(value) -> str:
    """A float as the shortest text that reads back as the same float32."""
    return f"{float(value):.9g}"


def _vec(values) -> str:
    return " ".join(_num(v) for v in np.ravel(values))


def _concrete_vehicle(params: VehicleParams) -> dict[str, np.ndarray]:
    """The concrete numbers of ``params`` (ValueError for traced values)."""
    values = {}
    for name in ("mass", "inertia", "arm", "yaw_coeff", "gravity"):
        value = concrete(getattr(params, name))
        if value is None:
            raise ValueError(f"crazyflie_mjcf needs concrete VehicleParams.{name}, got a tracer")
        values[name] = value
    return values


def crazyflie_mjcf(params: VehicleParams | None = None, dt: float = DEFAULT_DT) -> str:
    """MJCF text of the vehicle described by ``params`` (concrete numbers; default
    ``VehicleParams()``, whose model is the shipped ``assets/crazyflie.xml``).

    One free body ``crazyflie`` (centre of mass at its origin, diagonal inertia), four
    motor sites ``m1..m4`` at ``vehicle.motor_positions``, four thrust actuators (control
    = thrust, N, unclamped: the motor model clamps it) and visual-only geoms (the
    frame, arms, motors and propellers, front ones red). Euler integrator, timestep
    ``dt`` s, no contacts or constraints.
    """
    params = VehicleParams() if params is None else params
    p = _concrete_vehicle(params)
    if not float(dt) > 0:
        raise ValueError(f"crazyflie_mjcf dt must be > 0, got {dt!r}")
    motors = np.asarray(motor_positions(params))
    parts = []
    sites, actuators = [], []
    for i, pos in enumerate(motors, start=1):
        top = pos + np.array([0.0, 0.0, 0.008])
        color = _FRONT if pos[0] > 0 else _BACK
        parts += [
            f'      <geom name="arm{i}" type="capsule" fromto="0 0 0 {_vec(pos)}" size="0.0025"/>',
            f'      <geom name="motor{i}" type="cylinder" pos="{_vec(pos)}" size="0.0035 0.005"/>',
            f'      <geom name="prop{i}" type="cylinder" pos="{_vec(top)}" '
            f'size="{_num(_PROP_RADIUS)} 0.0005" rgba="{color}"/>',
        ]
        sites.append(f'      <site name="m{i}" pos="{_vec(pos)}" size="0.002"/>')
        gear = [0.0, 0.0, 1.0, 0.0, 0.0, MOTOR_SPIN[i - 1] * float(p["yaw_coeff"])]
        actuators.append(
            f'    <general name="motor{i}" site="m{i}" gear="{_vec(gear)}" ctrllimited="false"/>'
        )
    lines = [
        '<mujoco model="crazyflie">',
        "  <!-- Written by jaxogn.sim.mjx_backend.crazyflie_mjcf from VehicleParams. -->",
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="{_num(dt)}" integrator="Euler" jacobian="sparse" '
        f'gravity="0 0 {_num(-p["gravity"])}" density="0" viscosity="0">',
        '    <flag contact="disable" constraint="disable" spring="disable" damper="disable" '
        'eulerdamp="disable"/>',
        "  </option>",
        "  <default>",
        '    <geom contype="0" conaffinity="0" group="1" rgba="0.15 0.15 0.15 1"/>',
        "  </default>",
        "  <worldbody>",
        '    <body name="crazyflie" pos="0 0 1">',
        '      <freejoint name="root"/>',
        f'      <inertial pos="0 0 0" mass="{_num(p["mass"])}" '
        f'diaginertia="{_vec(p["inertia"])}"/>',
        '      <geom name="frame" type="box" size="0.015 0.015 0.003" rgba="0.2 0.5 0.2 1"/>',
        *parts,
        *sites,
        "    </body>",
        "  </worldbody>",
        "  <actuator>",
        *actuators,
        "  </actuator>",
        "</mujoco>",
    ]
    return "\n".join(lines) + "\n"


def shipped_mjcf() -> str:
    """Text of the shipped model ``jaxogn/sim/assets/crazyflie.xml``."""
    return resources.files("jaxogn.sim").joinpath("assets", ASSET).read_text()


@functools.cache
def _template() -> tuple[mjx.Model, mjx.Data]:
    """MJX model and zero data of the shipped vehicle, built once per process."""
    model = mujoco.MjModel.from_xml_string(shipped_mjcf())
    with jax.ensure_compile_time_eval():
        mx = mjx.put_model(model)
        return mx, mjx.make_data(mx)


def vehicle_model(params: VehicleParams, dt) -> mjx.Model:
    """The MJX model of ``params`` with timestep ``dt`` s (leaves may be traced)."""
    model, _ = _template()
    mass = jnp.asarray(params.mass, jnp.float32)
    gear = model.actuator_gear.at[:, 5].set(jnp.asarray(MOTOR_SPIN) * params.yaw_coeff)
    opt = model.opt.replace(
        timestep=jnp.asarray(dt, jnp.float32),
        gravity=jnp.stack([0.0, 0.0, -jnp.asarray(params.gravity, jnp.float32)]),
    )
    return model.replace(
        body_mass=model.body_mass.at[BODY].set(mass),
        body_subtreemass=model.body_subtreemass.at[0].set(mass).at[BODY].set(mass),
        body_inertia=model.body_inertia.at[BODY].set(jnp.asarray(params.inertia)),
        site_pos=model.site_pos.at[:4].set(motor_positions(params)),
        actuator_gear=gear,
        opt=opt,
    )


def mjx_step(
    params: VehicleParams, body: RigidBody, thrust: jnp.ndarray, dt, wind=None
) -> RigidBody:
    """Advance the body by ``dt`` s under motor ``thrust`` (4,) N in ``wind`` (3,)
    world m/s (``None``: still air) with ``mjx.step``.

    Same contract as ``dynamics.analytic_step``: semi-implicit Euler (velocities
    first, positions with the new velocities), drag of the air-relative velocity from
    the state at the start of the step (applied through ``xfrc_applied``, world frame,
    at the centre of mass).
    """
    model = vehicle_model(params, dt)
    _, data = _template()
    drag = drag_force(params, body.quat, body.vel, wind)
    data = data.replace(
        qpos=jnp.concatenate([body.pos, body.quat]),
        qvel=jnp.concatenate([body.vel, body.omega]),
        ctrl=jnp.asarray(thrust, jnp.float32),
        xfrc_applied=data.xfrc_applied.at[BODY, :3].set(drag),
    )
    data = mjx.step(model, data)
    return RigidBody(
        pos=data.qpos[:3], quat=data.qpos[3:7], vel=data.qvel[:3], omega=data.qvel[3:6]
    )
