"""The two executors of ``jaxogn.sim.physics``: the Pallas kernel
(``jaxogn.sim.pallas_kernel``, interpret mode on the CPU) against the ``lax`` loop
(``env.hold_action`` with ``rollout="jax"``, the reference) for each k in {5, 6, 7}
and for k_min == k_max, in wind, with a randomised vehicle and latency per env, with
traced parameters, under two levels of vmap, a whole ``env.step`` with
``rollout="pallas"``, and the kernel's Triton lowering (done on the CPU, for CUDA,
without compiling to PTX).

Tolerance: float leaves agree within rtol = 1e-5 and atol = 1e-5 in SI units (m, m/s,
rad/s, N, PWM), i.e. atol = 1e-5 rad = 5.7e-4 deg for the PID leaves kept in degrees
(attitude and rate loops, setpoints); the PID tick exactly. The two executors run one
physics, but XLA fuses the two programs differently (e.g. FMA contraction), so single
physics steps differ in the last bit, and the stiff rate loop (Kd / dt = 1250 PWM per
deg/s) amplifies that over the 80..112 steps of an agent step (the worst error seen over
384 random envs was 0.4x this tolerance, in the body rate).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.sharding import AbstractDevice, AbstractMesh

from jaxogn import env
from jaxogn.env import EnvParams, physics_params
from jaxogn.sim import pallas_kernel, physics
from jaxogn.task import variants
from jaxogn.task.params import action_to_command, make_task

RTOL = ATOL = 1e-5
#: PIDState leaves in degrees (deg, deg/s, deg s): atol 1e-5 rad in degrees.
DEGREE_LEAVES = ("att_rp", "att_yaw", "rate_rp", "rate_yaw", "att_sp", "yaw_sp")
NUM_ENVS = 12  # not a multiple of the 32-lane block: exercises the padding
PARAMS = EnvParams()
FIXED = EnvParams(k_min=6, k_max=6)


def random_sims(params: EnvParams, build, key, n: int):
    """``n`` vehicles hovering at random poses in (and up to 0.1 m outside) the flight
    area, then flown for one agent step of random commands by the reference, so that
    the PID integrals, held setpoints and tick are non-trivial."""
    k_pos, k_yaw, k_cmd, k_per = jax.random.split(key, 4)
    lo = np.asarray(params.task.area_low) - 0.1
    hi = np.asarray(params.task.area_high) + 0.1
    pos = jax.random.uniform(k_pos, (n, 3), minval=lo, maxval=hi)
    yaw = jax.random.uniform(k_yaw, (n,), minval=-np.pi, maxval=np.pi)
    sims = build.stack([build.sim(params, pos[i], yaw[i]) for i in range(n)])
    periods = jax.random.randint(k_per, (n,), params.k_min, params.k_max + 1)
    return reference(params)(sims, random_commands(params, k_cmd, n), periods)


def random_commands(params: EnvParams, key, n: int):
    """(n, 4) PID commands of uniform actions in [-1, 1]^4."""
    actions = jax.random.uniform(key, (n, 4), minval=-1.0, maxval=1.0)
    return jax.vmap(lambda a: action_to_command(params.task, a, False))(actions)


def cases(params: EnvParams, build, seed: int, n: int = NUM_ENVS):
    """(sims, commands, periods) with every k in [k_min, k_max] among the envs."""
    keys = jax.random.split(jax.random.PRNGKey(seed), 2)
    sims = random_sims(params, build, keys[0], n)
    ks = np.arange(params.k_min, params.k_max + 1)
    periods = jnp.asarray(np.resize(ks, n), jnp.int32)
    return sims, random_commands(params, keys[1], n), periods


_REFERENCES = {}


def reference(params: EnvParams):
    """The jitted, vmapped ``lax`` executor (one per k range, compiled once)."""
    key = (params.k_min, params.k_max)
    if key not in _REFERENCES:
        _REFERENCES[key] = jax.jit(jax.vmap(lambda s, c, k: env.hold_action(params, s, c, k)))
    return _REFERENCES[key]


def pallas(params: EnvParams):
    """``params`` with the Pallas executor."""
    return params.replace(rollout="pallas")


def variant_step(params: EnvParams):
    """The jitted, vmapped ``env.hold_action`` of per-env wind, randomised vehicle,
    latency and previous command."""

    def one(sim, command, k, wind, vehicle, latency, previous):
        p = params.replace(vehicle=vehicle)
        return env.hold_action(p, sim, command, k, wind, latency, previous)

    return jax.jit(jax.vmap(one))


def variant_cases(build, seed: int):
    """(sims, commands, periods, wind, vehicle, latency, previous) of ``NUM_ENVS``
    envs: winds up to 2 m/s, the ``randomised`` preset's vehicles and latencies."""
    sims, commands, periods = cases(PARAMS, build, seed)
    keys = jax.random.split(jax.random.PRNGKey(100 + seed), NUM_ENVS + 2)
    task = make_task({"randomisation": {}})
    start = jnp.asarray(task.start_pos)

    def draw(key):
        return variants.draw_variants(key, task, PARAMS.vehicle, start, start)

    drawn = jax.vmap(draw)(keys[:NUM_ENVS])
    wind = jax.random.uniform(keys[-2], (NUM_ENVS, 3), minval=-2.0, maxval=2.0)
    previous = random_commands(PARAMS, keys[-1], NUM_ENVS)
    assert int(jnp.max(drawn.latency)) > 0
    vehicles = jax.vmap(lambda d: d.applied_to(PARAMS.vehicle))(drawn.vehicle)  # every leaf
    return sims, commands, periods, wind, vehicles, drawn.latency, previous


def assert_same_sim(got, want):
    got_leaves = jax.tree_util.tree_leaves_with_path(got)
    assert jax.tree.structure(got) == jax.tree.structure(want)
    for (path, g), w in zip(got_leaves, jax.tree.leaves(want), strict=True):
        g, w = np.asarray(g), np.asarray(w)
        assert g.shape == w.shape and g.dtype == w.dtype, jax.tree_util.keystr(path)
        if np.issubdtype(w.dtype, np.integer):
            np.testing.assert_array_equal(g, w, err_msg=jax.tree_util.keystr(path))
        else:
            name = jax.tree_util.keystr(path)
            atol = ATOL * (180.0 / np.pi if any(d in name for d in DEGREE_LEAVES) else 1.0)
            np.testing.assert_allclose(g, w, rtol=RTOL, atol=atol, err_msg=name)


def test_sim_of_round_trip(build):
    sims, _, _ = cases(PARAMS, build, 0)
    same = env.sim_of(sims)
    assert isinstance(same, physics.Sim) and len(jax.tree.leaves(same)) == 24
    jax.tree.map(np.testing.assert_array_equal, env.sim_state_of(same), sims)


def test_vec_form_is_the_array_form_per_component():
    """The physics on ``Vec`` components (the kernel's form) and on stacked arrays (the
    lax executor's) are one computation: equal to float32 round-off."""
    keys = jax.random.split(jax.random.PRNGKey(8), 3)
    q = jax.random.normal(keys[0], (NUM_ENVS, 4))
    q = q / jnp.linalg.norm(q, axis=-1, keepdims=True)
    v = jax.random.normal(keys[1], (NUM_ENVS, 3))
    command = random_commands(PARAMS, keys[2], NUM_ENVS)
    task = PARAMS.task

    def both(fn, *args):
        arrays = jax.vmap(fn)(*args)
        comps = fn(*(physics.split(a, a.shape[-1]) for a in args))
        np.testing.assert_allclose(physics.stack(comps), arrays, rtol=1e-6, atol=1e-6)

    both(physics.rotate, q, v)
    both(lambda q, w: physics.quat_integrate(q, w, PARAMS.dt), q, 50.0 * v)
    both(lambda q, v: physics.drag_force(PARAMS.vehicle, q, v, 0.5 * v), q, v)
    both(
        lambda c, p: physics.constrain_command(
            task.area_low, task.area_high, True, c, 1.5 * p, p[0]
        ),
        command,
        v,
    )


@pytest.mark.parametrize("params", [PARAMS, FIXED], ids=["k5-7", "k6-fixed"])
def test_pallas_kernel_matches_lax_executor(build, params):
    sims, commands, periods = cases(params, build, 2)
    got = jax.jit(lambda s, c, k: env.hold_action(pallas(params), s, c, k))(sims, commands, periods)
    assert_same_sim(got, reference(params)(sims, commands, periods))


@pytest.mark.parametrize("parts", ["wind", "randomised", "all"])
def test_pallas_kernel_matches_lax_executor_in_the_variants(build, parts):
    """Per-env wind, randomised vehicle and latency (with the previous command) reach
    the kernel as per-lane inputs; a variant that is off is ``None`` (the nominal
    vehicle: its leaves baked)."""
    sims, commands, periods, wind, vehicle, latency, previous = variant_cases(build, 3)
    nominal = jax.tree.map(lambda x: jnp.broadcast_to(x, (NUM_ENVS, *jnp.shape(x))), PARAMS.vehicle)
    if parts == "wind":
        vehicle, latency, previous = nominal, jnp.zeros_like(latency), previous
    if parts == "randomised":
        wind = jnp.zeros_like(wind)
    args = (sims, commands, periods, wind, vehicle, latency, previous)
    want = variant_step(PARAMS)(*args)
    assert_same_sim(variant_step(pallas(PARAMS))(*args), want)
    assert not np.allclose(want.body.pos, reference(PARAMS)(sims, commands, periods).body.pos)


def test_pallas_kernel_of_one_unbatched_env(build):
    sims, commands, periods = cases(PARAMS, build, 3)
    one = jax.tree.map(lambda x: x[1], sims)
    got = jax.jit(lambda s, c, k: env.hold_action(pallas(PARAMS), s, c, k))(
        one, commands[1], periods[1]
    )
    want = reference(PARAMS)(sims, commands, periods)
    assert_same_sim(got, jax.tree.map(lambda x: x[1], want))


def test_nested_vmap_folds_into_one_kernel(build):
    seeds, envs = 2, 3
    sims, commands, periods = cases(PARAMS, build, 4)
    split = lambda x: x[: seeds * envs].reshape(seeds, envs, *x.shape[1:])
    sims, commands, periods = jax.tree.map(split, (sims, commands, periods))

    def nested(params):
        return jax.jit(jax.vmap(jax.vmap(lambda s, c, k: env.hold_action(params, s, c, k))))

    kernel = nested(pallas(PARAMS))
    want = nested(PARAMS)(sims, commands, periods)
    assert_same_sim(kernel(sims, commands, periods), want)
    # One pallas_call over all 6 envs (one 32-lane program), not a grid of 1-env programs.
    jaxpr = str(jax.make_jaxpr(kernel)(sims, commands, periods))
    assert jaxpr.count("pallas_call[") == 1
    assert "grid=(1,)" in jaxpr.replace(" ", "")


def test_env_step_with_pallas_rollout_matches_default(build):
    n = 4
    keys = jax.random.split(jax.random.PRNGKey(5), n)
    _, state = jax.vmap(env.reset, in_axes=(0, None))(keys, PARAMS)
    actions = jax.random.uniform(jax.random.PRNGKey(6), (n, 4), minval=-1.0, maxval=1.0)

    def run(params):
        step = jax.vmap(env.step, in_axes=(0, 0, 0, None))
        return jax.jit(lambda k, s, a: step(k, s, a, params))(keys, state, actions)

    obs, new, reward, terminated, truncated, info = run(pallas(PARAMS))
    want = run(PARAMS)
    np.testing.assert_allclose(obs, want[0], rtol=RTOL, atol=ATOL)
    np.testing.assert_allclose(reward, want[2], rtol=RTOL, atol=ATOL)
    np.testing.assert_array_equal(terminated, want[3])
    np.testing.assert_array_equal(truncated, want[4])
    np.testing.assert_array_equal(info["cause"], want[5]["cause"])
    assert_same_sim(new.sim, want[1].sim)


def test_traced_params_become_lane_inputs(build):
    """Params passed to ``jit`` as an argument (every leaf traced) run in the kernel
    as per-lane inputs, the bool ``constrain_actions`` included."""
    sims, commands, periods = cases(PARAMS, build, 6)

    def hold(params, s, c, k):
        return env.hold_action(params, s, c, k)

    got = jax.jit(hold)(pallas(PARAMS), sims, commands, periods)
    jaxpr = str(jax.make_jaxpr(hold)(pallas(PARAMS), sims, commands, periods))
    assert jaxpr.count("pallas_call[") == 1
    assert_same_sim(got, reference(PARAMS)(sims, commands, periods))


def test_other_backends_are_refused():
    with pytest.raises(ValueError, match="rollout"):
        EnvParams(rollout="cuda")
    with pytest.raises(ValueError, match="analytic"):
        EnvParams(rollout="pallas", backend="mjx")


def test_kernel_lowers_to_triton_for_cuda(build):
    """Every primitive of the kernel has a Pallas Triton lowering rule and the block
    shapes are legal: the CUDA lowering (TTIR, no PTX) runs on the CPU, with every
    variant's per-lane inputs."""
    args = variant_cases(build, 7)
    params = pallas(PARAMS)

    def one(sim, command, k, wind, vehicle, latency, previous):
        p = physics_params(params.replace(vehicle=vehicle))
        sim = env.sim_of(sim)
        args = (p, env.schedule(params), sim, command, k, wind, latency, previous)
        return pallas_kernel.hold_action(*args, interpret=False)

    fn = jax.jit(jax.vmap(one))
    # Triton's lowering asks which GPU it is for (jax >= 0.11 asks the default device,
    # here a CPU): an abstract H100 answers
    h100 = AbstractDevice(device_kind="NVIDIA H100 80GB HBM3", num_cores=None, platform="cuda")
    with jax.sharding.use_abstract_mesh(AbstractMesh((1,), ("x",), abstract_device=h100)):
        text = fn.trace(*args).lower(lowering_platforms=("cuda",)).as_text()
    assert text.count("stablehlo.custom_call") == 1
    assert "triton" in text
