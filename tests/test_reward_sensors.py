"""Reward terms, virtual target sensors and observation layouts against hand-computed
values at constructed states (D_g = 0.345 m, D_risk = 0.22 m, goal zone [0.22, 0.47) m,
sensor lambda = 0.5 m, flight area [-1.15, 1.15]^2 x [0.25, 2.0] m)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxogn.sim.dynamics import RigidBody, euler_to_quat
from jaxogn.task.params import TaskParams
from jaxogn.task.reward import reward_terms
from jaxogn.task.sensors import observe, sensor_activations

TASK = TaskParams()
S = float(np.sqrt(0.5))


def terms(pos, yaw, target, prev_pos=None, dt_step=0.16):
    prev = pos if prev_pos is None else prev_pos
    f = lambda v: jnp.asarray(v, jnp.float32)
    out = reward_terms(TASK, f(prev), f(pos), jnp.float32(yaw), f(target), dt_step)
    return {k: np.asarray(v) for k, v in out.items()}


def test_task_distances():
    assert TASK.d_risk == pytest.approx(0.22)
    assert TASK.d_goal == pytest.approx(0.345)
    assert TASK.goal_outer == pytest.approx(0.47)


def test_pose_and_velocity_terms_at_a_generic_state():
    # UAV at (0, 0, 1) heading -90 deg, target at (0.3, 0.4, 1.3); it was at (0, 0, 1.3).
    # d = sqrt(0.34) = 0.583095, D_xy = 0.5, bearing = atan2(0.4, 0.3) = 0.927295 rad.
    t = terms((0.0, 0.0, 1.0), -np.pi / 2, (0.3, 0.4, 1.3), prev_pos=(0.0, 0.0, 1.3))
    assert t["distance"] == pytest.approx(0.583095, abs=1e-5)
    assert t["r_dist"] == pytest.approx(-0.690131, abs=1e-5)  # -|1 - 0.583095 / 0.345|
    assert t["r_ori"] == pytest.approx(-0.795167, abs=1e-5)  # |wrap(-pi/2 - 0.927295)| / pi
    assert t["r_elev"] == pytest.approx(-0.344042, abs=1e-5)  # atan2(0.3, 0.5) / (pi / 2)
    assert t["r_pose"] == pytest.approx(-0.690131 - 0.795167 - 0.344042, abs=3e-5)
    assert t["r_vel"] == pytest.approx(-0.519345, abs=1e-4)  # (0.5 - 0.583095) / 0.16
    assert t["pose_product"] == pytest.approx(0.041635, abs=1e-5)
    assert t["r_penalty"] == 0.0
    assert not (t["outside"] or t["in_risk"] or t["in_goal"] or t["goal_pose"])


def test_orientation_error_wraps_across_pi():
    # Heading 3 rad, bearing -3 rad: the error is 6 - 2 pi = -0.283185, not 6.
    target = (0.4 * np.cos(-3.0), 0.4 * np.sin(-3.0), 1.0)
    t = terms((0.0, 0.0, 1.0), 3.0, target)
    assert t["r_ori"] == pytest.approx(-0.090141, abs=1e-5)
    assert t["r_dist"] == pytest.approx(-0.159420, abs=1e-5)  # d = 0.4
    assert t["r_elev"] == pytest.approx(0.0, abs=1e-6)
    assert t["in_goal"]
    assert not t["goal_pose"]  # product 0.764809 < 0.95


def test_velocity_reward_is_distance_closed_per_second():
    # From 0.6 m to 0.5 m in a 7-period step (0.224 s): +0.446429 per second.
    t = terms((0.5, 0.0, 1.0), 0.0, (1.0, 0.0, 1.0), prev_pos=(0.4, 0.0, 1.0), dt_step=0.224)
    assert t["r_vel"] == pytest.approx(0.1 / 0.224, abs=1e-4)


@pytest.mark.parametrize(
    ("distance", "yaw", "success"),
    [
        (0.345, 0.0, True),  # exactly the goal pose: product 1
        (0.33, 0.0, True),  # product 1 - 0.043478 = 0.956522
        (0.36, 0.0, True),  # same on the far side
        (0.345, 0.2, False),  # r_ori = -0.063662: product 0.936338
        (0.30, 0.0, False),  # product 0.869565
        (0.2, 0.0, False),  # risk zone
        (0.5, 0.0, False),  # beyond the goal zone (0.47 m)
    ],
)
def test_success_needs_goal_pose_inside_the_goal_zone(distance, yaw, success):
    # Target at grid point (0.95, 0.95, 1.55); the UAV on the line toward the origin,
    # at the target's height, heading toward it (bearing pi/4) plus ``yaw``.
    target = np.array([0.95, 0.95, 1.55])
    pos = target - distance * np.array([S, S, 0.0])
    t = terms(pos, np.pi / 4 + yaw, target)
    assert bool(t["goal_pose"]) is success
    assert bool(t["in_risk"]) is (distance < 0.22)
    assert bool(t["in_goal"]) is (0.22 <= distance < 0.47)
    if distance == 0.345 and yaw == 0.0:
        assert t["r_dist"] == pytest.approx(0.0, abs=1e-5)
        assert t["r_ori"] == pytest.approx(0.0, abs=1e-6)
        assert t["r_elev"] == pytest.approx(0.0, abs=1e-6)


def test_zone_penalties():
    # Risk zone: d = 0.1, r_dist = -|1 - 0.1 / 0.345| = -0.710145.
    risk = terms((0.0, 0.85, 0.5), np.pi / 2, (0.0, 0.95, 0.5))
    assert risk["in_risk"] and not risk["outside"]
    assert risk["r_penalty"] == -2.0
    assert risk["r_dist"] == pytest.approx(-0.710145, abs=1e-5)
    # Outside (x > 1.15) at the goal pose distance facing the target (product 0.985507):
    # penalised and no success.
    out = terms((1.3, 0.0, 1.0), np.pi, (0.95, 0.0, 1.0))
    assert out["outside"] and out["in_goal"] and not out["in_risk"]
    assert out["pose_product"] == pytest.approx(0.985507, abs=1e-5)
    assert out["r_penalty"] == -2.0
    assert not out["goal_pose"]
    # Outside and in the risk zone at once: still a single -2.
    both = terms((1.2, 0.0, 1.0), np.pi, (1.1, 0.0, 1.0))
    assert both["outside"] and both["in_risk"]
    assert both["r_penalty"] == -2.0
    # Below the floor of the area.
    assert terms((0.0, 0.0, 0.2), 0.0, (0.95, 0.0, 0.5))["outside"]


# --- virtual target sensors --------------------------------------------------------------


def activations(rel, yaw=0.0):
    """Sensor activations with the target at ``rel`` (world offset, m) from (0, 0, 1)."""
    pos = jnp.array([0.0, 0.0, 1.0])
    return np.asarray(sensor_activations(TASK, pos, jnp.float32(yaw), pos + jnp.asarray(rel)))


def test_sensor_activations_hand_computed():
    # Order: back, left, right, front_up, front, front_down. At 0.5 m the closeness is
    # 0.5 / (0.5 + 0.5) = 0.5; a 45 deg boresight sees cos 45 = 0.707107 of it.
    half = 0.5
    cases = {
        "ahead": ((0.5, 0.0, 0.0), [0, 0, 0, half * S, half, half * S]),
        "behind": ((-0.5, 0.0, 0.0), [half, 0, 0, 0, 0, 0]),
        "left": ((0.0, 0.5, 0.0), [0, half, 0, 0, 0, 0]),
        "right": ((0.0, -0.5, 0.0), [0, 0, half, 0, 0, 0]),
        # Above-front at 45 deg: d = 0.707107, c = 0.5 / 1.207107 = 0.414214.
        "above_front": ((0.5, 0.0, 0.5), [0, 0, 0, 0.414214, 0.414214 * S, 0]),
        "below_front": ((0.5, 0.0, -0.5), [0, 0, 0, 0, 0.414214 * S, 0.414214]),
    }
    for name, (rel, expected) in cases.items():
        np.testing.assert_allclose(activations(rel), expected, atol=1e-6, err_msg=name)


def test_sensors_are_in_the_yaw_aligned_frame():
    # Heading +90 deg: world +y is ahead, world +x to the right, world -x to the left.
    ahead = [0, 0, 0, 0.5 * S, 0.5, 0.5 * S]
    np.testing.assert_allclose(activations((0.0, 0.5, 0.0), np.pi / 2), ahead, atol=1e-6)
    np.testing.assert_allclose(
        activations((0.5, 0.0, 0.0), np.pi / 2), [0, 0, 0.5, 0, 0, 0], atol=1e-6
    )
    np.testing.assert_allclose(
        activations((-0.5, 0.0, 0.0), np.pi / 2), [0, 0.5, 0, 0, 0, 0], atol=1e-6
    )
    # Heading 180 deg, target above-behind in the world = above-front in the body.
    np.testing.assert_allclose(
        activations((-0.5, 0.0, 0.5), np.pi), [0, 0, 0, 0.414214, 0.414214 * S, 0], atol=1e-6
    )


def test_sensor_observations_stay_in_unit_range():
    rng = np.random.default_rng(1)
    pos = rng.uniform([-3, -3, -1], [3, 3, 4], (512, 3)).astype(np.float32)
    target = rng.uniform([-1, -1, 0.5], [1, 1, 1.6], (512, 3)).astype(np.float32)
    yaw = rng.uniform(-np.pi, np.pi, 512).astype(np.float32)
    a = jax.vmap(lambda p, y, t: sensor_activations(TASK, p, y, t))(pos, yaw, target)
    assert np.all(np.asarray(a) >= 0.0) and np.all(np.asarray(a) <= 1.0)
    # A target on top of the UAV reads all-zero direction, not NaN.
    np.testing.assert_allclose(activations((0.0, 0.0, 0.0)), 0.0)


# --- observation layouts -----------------------------------------------------------------

# Body at (0.5, -0.23, 1.5), roll 0.3, pitch -0.2, yaw 2.0 rad, body rates (1, -0.5, 2)
# rad/s, world velocity (0.3, -0.2, 0.1) m/s; target at grid point (0.95, -0.95, 0.5).
BODY = RigidBody(
    pos=jnp.array([0.5, -0.23, 1.5]),
    quat=euler_to_quat(0.3, -0.2, 2.0),
    vel=jnp.array([0.3, -0.2, 0.1]),
    omega=jnp.array([1.0, -0.5, 2.0]),
)
TARGET = jnp.array([0.95, -0.95, 0.5])
O_BASE = [
    0.3 / np.pi,  # 0.095493
    -0.2 / (np.pi / 2),  # -0.127324
    2.0 / np.pi,  # 0.636620
    1.0 / np.pi,  # 0.318310
    -0.5 / (np.pi / 2),  # -0.318310
    2.0 / np.pi,  # 0.636620
    0.434783,  # 2 (0.5 + 1.15) / 2.3 - 1
    -0.2,  # 2 (-0.23 + 1.15) / 2.3 - 1
    0.428571,  # 2 (1.5 - 0.25) / 1.75 - 1
    0.3,
    -0.2,
    0.1,
]


def test_base_observation_layout():
    np.testing.assert_allclose(observe(TASK, BODY, TARGET, "base"), O_BASE, atol=1e-5)


def test_target_coordinate_observation_layout():
    # eta = atan2(-0.72, 0.45) = -1.012197 rad; target scaled to the area.
    tc = [-0.322192, 0.826087, -0.826087, -0.714286]
    np.testing.assert_allclose(observe(TASK, BODY, TARGET, "tc"), O_BASE + tc, atol=1e-5)


def test_target_sensor_observation_layout():
    # Level-frame offset (-0.841960, -0.109558, -1.0), d = 1.311831, c = 0.275964;
    # u = (-0.641821, -0.083515, -0.762293): back 0.641821, right 0.083515,
    # front_down (u_x - u_z) / sqrt 2 = 0.085191, the rest 0; observation 2 c max(0, .) - 1.
    ts = [-0.645761, -1.0, -0.953905, -1.0, -1.0, -0.952983]
    np.testing.assert_allclose(observe(TASK, BODY, TARGET, "ts"), O_BASE + ts, atol=1e-5)


def test_observations_are_clipped():
    fast = BODY.replace(vel=jnp.array([2.0, -3.0, 0.5]), pos=jnp.array([1.5, 0.0, 1.0]))
    obs = np.asarray(observe(TASK, fast, TARGET, "ts"))
    assert obs.shape == (18,)
    np.testing.assert_allclose(obs[[6, 9, 10, 11]], [1.0, 1.0, -1.0, 0.5], atol=1e-6)
    assert np.all(np.abs(obs) <= 1.0)
