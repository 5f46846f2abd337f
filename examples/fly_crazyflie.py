"""Fly a jaxogn policy on a Crazyflie 2.x toward a target, or simulate the flight.

    jaxogn export runs/td3-paper --format npz --out policy.npz --seed 0
    pip install 'jaxogn[crazyflie]'                   # cflib, for a real flight
    python examples/fly_crazyflie.py policy.npz --target 0.6 0.0 1.0 \\
        --uri radio://0/80/2M/E7E7E7E7E7
    python examples/fly_crazyflie.py policy.npz --target 0.6 0.0 1.0 --dry-run
    python examples/fly_crazyflie.py expert --target 0.6 0.0 1.0 --dry-run

Each policy step reads the Crazyflie's state estimate (position, velocity, attitude,
body rates), builds the observation the policy was trained on from it and the target
position (``jaxogn.task.sensors.observe``: the target sensors are virtual, computed
from the pose, as in the paper's real-world runs), runs the policy, and holds its
command for the policy's period (``hold`` control periods of 32 ms, the middle of the
trained reaction time) by sending a body-velocity setpoint every control period
(with the env's guard that stops it flying further out of the arena):
cflib's hover setpoint (body vx, vy; yaw rate; a height setpoint that integrates the
commanded vz, as the firmware's hover mode does). The flight ends when the UAV is in
the goal ring facing the target (the env's success test) or after ``--max-time``, and
the Crazyflie then lands.

``--dry-run`` replaces the radio by jaxogn's simulator (the same vehicle, firmware PID
and physics the policy trained in): the same loop, the same observation and command
code, only the link differs. The policy is an exported .npz (run with NumPy,
``jaxogn.export_numpy_loader``) or ``expert``, the scripted expert of
``jaxogn.envs.expert`` that steers from the same state estimate. Exit status: 0 when
the target was reached, 1 when not, 2 for bad input (one line).
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from jaxogn import env as ogn
from jaxogn.envs.expert import expert_action
from jaxogn.export_numpy_loader import load_policy
from jaxogn.sim.dynamics import RigidBody, euler_to_quat
from jaxogn.task.params import DISCRETE_ACTIONS, constrain_command, make_task
from jaxogn.task.reward import reward_terms
from jaxogn.task.sensors import observe

EXIT_USAGE = 2


class UsageError(ValueError):
    """Bad input: one line, exit status 2."""


@dataclass(frozen=True)
class Estimate:
    """The Crazyflie's state estimate in jaxogn's frames (world z up, yaw CCW from +x).

    Attributes:
        pos: world position, m (3,).  vel: world velocity, m/s (3,).
        rpy: roll, pitch, yaw, rad (3,).  omega: body rates, rad/s (3,).
    """

    pos: np.ndarray
    vel: np.ndarray
    rpy: np.ndarray
    omega: np.ndarray

    def body(self) -> RigidBody:
        """As the simulator's rigid body."""
        f32 = lambda x: jnp.asarray(x, jnp.float32)
        quat = euler_to_quat(*(f32(a) for a in self.rpy))
        return RigidBody(pos=f32(self.pos), quat=quat, vel=f32(self.vel), omega=f32(self.omega))


# ---- the policy: observation in, command (vx, vy, vz m/s, yaw rate rad/s) out -------------
@dataclass(frozen=True)
class Controller:
    """A policy with what it needs: ``command(estimate)`` -> (4,) SI command.

    Attributes:
        task: the task (arena, target, action scale) the observation is built for.
        observation: 'ts' or 'tc'.  act: obs (obs_dim,) -> action (4,) or an index.
        discrete: whether ``act`` gives an index into ``DISCRETE_ACTIONS``.
        expert: the scripted expert (reads the estimate, not the observation).
    """

    task: object
    observation: str
    act: Callable
    discrete: bool = False
    expert: bool = False

    def command(self, estimate: Estimate) -> np.ndarray:
        target = jnp.asarray(self.task.targets[0], jnp.float32)
        if self.expert:
            action = _expert(self.task, estimate.body(), target)
        else:
            obs = np.asarray(_observe(self.task, estimate.body(), target, self.observation))
            action = self.act(obs)
        unit = DISCRETE_ACTIONS[int(action)] if self.discrete else np.clip(action, -1.0, 1.0)
        command = np.asarray(unit, np.float32) * np.asarray(self.task.action_scale, np.float32)
        return np.asarray(_guard(self.task, command, estimate.pos, estimate.rpy[2]))


@jax.jit
def _expert(task, body: RigidBody, target):
    params = ogn.EnvParams(task=task)
    _, state = ogn.reset_to_target(None, 0, params)
    return expert_action(None, state.replace(sim=state.sim.replace(body=body)), params)


_observe = jax.jit(observe, static_argnums=3)
#: The env's area guard: velocity components that would carry the UAV further out of
#: the flight area are zeroed (the simulator applies it too; the firmware does not).
_guard = jax.jit(constrain_command)


def load_controller(policy: str, target) -> Controller:
    """``expert`` or an exported .npz, steering to ``target`` (x, y, z) m."""
    task = make_task({"targets": [list(target)]})
    if policy == "expert":
        return Controller(task, "ts", act=None, expert=True)
    try:
        act = load_policy(policy)
    except (OSError, ValueError, KeyError) as e:
        raise UsageError(f"{policy}: not a policy exported with --format npz ({e})") from None
    meta = act.meta
    return Controller(
        task, meta["observation"]["kind"], act, discrete=meta["action"]["type"] == "discrete"
    )


def reached(task, estimate: Estimate) -> bool:
    """The env's success test: in the goal ring, facing the target."""
    return bool(_goal_pose(task, jnp.asarray(estimate.pos, jnp.float32), estimate.rpy[2]))


@jax.jit
def _goal_pose(task, pos, yaw):
    target = jnp.asarray(task.targets[0], jnp.float32)
    return reward_terms(task, pos, pos, yaw, target, 0.0)["goal_pose"]


# ---- links: the Crazyflie over the radio, or the simulator ---------------------------------
class SimulatedLink:
    """jaxogn's simulator in the Crazyflie's place: ``hold`` steps its physics."""

    def __init__(self, task, period: float):
        self.params = ogn.EnvParams(task=task)
        self.period = period
        self.sim = ogn.initial_sim(self.params)
        self.clock = 0.0
        self._step = jax.jit(ogn.control_period)

    def estimate(self) -> Estimate:
        from jaxogn.sim.dynamics import quat_to_euler

        b = self.sim.body
        rpy = quat_to_euler(b.quat)
        return Estimate(*(np.asarray(x, float) for x in (b.pos, b.vel, rpy, b.omega)))

    def hold(self, command: np.ndarray, periods: int) -> None:
        for _ in range(periods):
            self.sim = self._step(self.params, self.sim, jnp.asarray(command))
            self.clock += self.period

    def close(self) -> None:
        """Nothing to land."""


class CrazyflieLink:
    """A Crazyflie over cflib: the state estimate logged at 100 Hz, hover setpoints
    sent every control period. Takes off to the start height on opening and lands on
    ``close``."""

    LOG = (
        ("stateEstimate.x", "stateEstimate.y", "stateEstimate.z"),
        ("stateEstimate.vx", "stateEstimate.vy", "stateEstimate.vz"),
        ("stabilizer.roll", "stabilizer.pitch", "stabilizer.yaw"),
        ("gyro.x", "gyro.y", "gyro.z"),
    )

    def __init__(self, uri: str, period: float, height: float):
        import cflib.crtp
        from cflib.crazyflie import Crazyflie
        from cflib.crazyflie.log import LogConfig
        from cflib.crazyflie.syncCrazyflie import SyncCrazyflie

        cflib.crtp.init_drivers()
        self.period = period
        self.clock = 0.0
        self.scf = SyncCrazyflie(uri, cf=Crazyflie(rw_cache="./cache"))
        self.scf.open_link()
        self.cf = self.scf.cf
        self.values: dict[str, float] = {}
        for i, names in enumerate(self.LOG):  # a log block holds at most 26 bytes
            block = LogConfig(name=f"jaxogn{i}", period_in_ms=10)
            for name in names:
                block.add_variable(name, "float")
            self.cf.log.add_config(block)
            block.data_received_cb.add_callback(lambda t, data, c: self.values.update(data))
            block.start()
        self.cf.param.set_value("kalman.resetEstimation", "1")
        time.sleep(2.0)  # the estimator settles
        self.z_set = 0.0
        while self.z_set < height:  # take off at 0.25 m/s
            self.z_set = min(height, self.z_set + 0.25 * period)
            self._send(np.zeros(4))

    def estimate(self) -> Estimate:
        v = self.values
        get = lambda names: np.array([v[n] for n in names], float)
        pos, vel, rpy_deg, gyro_deg = (get(names) for names in self.LOG)
        # The firmware logs pitch with the opposite sign (its legacy convention).
        rpy = np.deg2rad(rpy_deg * np.array([1.0, -1.0, 1.0]))
        return Estimate(pos, vel, rpy, np.deg2rad(gyro_deg))

    def _send(self, command: np.ndarray) -> None:
        """One hover setpoint: body vx, vy (m/s), yaw rate (cflib counts clockwise
        positive, deg/s), and the height setpoint advanced by vz."""
        vx, vy, vz, yaw_rate = (float(c) for c in command)
        self.z_set = max(0.0, self.z_set + vz * self.period)
        self.cf.commander.send_hover_setpoint(vx, vy, -math.degrees(yaw_rate), self.z_set)
        time.sleep(self.period)
        self.clock += self.period

    def hold(self, command: np.ndarray, periods: int) -> None:
        for _ in range(periods):
            self._send(command)

    def close(self) -> None:
        """Descend at 0.25 m/s, stop the motors, close the radio link."""
        while self.z_set > 0.05:
            self._send(np.array([0.0, 0.0, -0.25, 0.0]))
        self.cf.commander.send_stop_setpoint()
        self.scf.close_link()


# ---- the flight: the same loop for both links -----------------------------------------------
def fly(link, controller: Controller, hold: int, max_time: float) -> tuple[bool, float]:
    """Policy steps until the target is reached or ``max_time`` s pass: (reached,
    seconds). Each step holds the command for ``hold`` control periods."""
    try:
        while link.clock < max_time:
            estimate = link.estimate()
            if reached(controller.task, estimate):
                return True, link.clock
            link.hold(controller.command(estimate), hold)
        return reached(controller.task, link.estimate()), link.clock
    finally:
        link.close()


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("policy", help="an exported policy .npz (jaxogn export --format npz), or expert")
    p.add_argument(
        "--target", nargs=3, type=float, required=True, metavar=("X", "Y", "Z"), help="m"
    )
    p.add_argument("--dry-run", action="store_true", help="fly the simulator, not the radio")
    p.add_argument("--uri", default="radio://0/80/2M/E7E7E7E7E7", help="Crazyflie radio URI")
    p.add_argument("--max-time", type=float, default=30.0, help="flight time limit, s")
    p.add_argument(
        "--hold",
        type=int,
        default=None,
        help="control periods per policy step (default: the middle of the trained range)",
    )
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        controller = load_controller(args.policy, args.target)
        params = ogn.EnvParams(task=controller.task)
        hold = args.hold or (params.k_min + params.k_max) // 2
        period = float(params.control_period)
        if args.dry_run:
            link = SimulatedLink(controller.task, period)
        elif importlib.util.find_spec("cflib") is None:
            raise UsageError("a real flight needs cflib: pip install 'jaxogn[crazyflie]'")
        else:
            link = CrazyflieLink(args.uri, period, float(controller.task.start_pos[2]))
    except (UsageError, ValueError) as e:
        print(f"fly_crazyflie: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    ok, seconds = fly(link, controller, hold, args.max_time)
    where = "simulated" if args.dry_run else "flown"
    verdict = "reached" if ok else "did not reach"
    print(f"{where}: {verdict} the target {tuple(args.target)} after {seconds:.1f} s")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
