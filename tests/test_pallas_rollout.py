"""The Pallas rollout (``jaxogn.pallas_rollout``) against the vector-form reference
``env.hold_action``: the component form in plain JAX, the kernel (interpret mode on
the CPU) for each k in {5, 6, 7} and for k_min == k_max, under two levels of vmap, a
whole ``env.step`` with ``rollout="pallas"``, and the kernel's Triton lowering (done
on the CPU, for CUDA, without compiling to PTX).

Tolerance: float leaves agree within rtol = 1e-5 and atol = 1e-5 in SI units (m, m/s,
rad/s, N, PWM), i.e. atol = 1e-5 rad = 5.7e-4 deg for the PID leaves kept in degrees
(attitude and rate loops, setpoints); the PID tick exactly. The two programs are
fused differently by XLA (e.g. FMA contraction), so single physics steps differ in
the last bit, and the stiff rate loop (Kd / dt = 1250 PWM per deg/s) amplifies that
over the 80..112 steps of an agent step: the worst error seen over 384 random envs
is 0.4x this tolerance (in the body rate), where the reference itself moves by
about a third of that between its ``unroll=True`` and ``unroll=False`` variants.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxogn import env
from jaxogn import pallas_rollout as pr
from jaxogn.env import EnvParams
from jaxogn.task.params import action_to_command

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
    """The jitted, vmapped ``env.hold_action`` (one per k range, compiled once)."""
    key = (params.k_min, params.k_max)
    if key not in _REFERENCES:
        _REFERENCES[key] = jax.jit(jax.vmap(lambda s, c, k: env.hold_action(params, s, c, k)))
    return _REFERENCES[key]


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


def test_pack_unpack_round_trip(build):
    sims, _, _ = cases(PARAMS, build, 0)
    comps = pr.pack(sims)
    assert tuple(comps) == pr.COMPONENTS
    assert all(v.shape == (NUM_ENVS,) for v in comps.values())
    assert comps["pid_tick"].dtype == jnp.int32
    back = pr.unpack(comps, sims)
    jax.tree.map(np.testing.assert_array_equal, back, sims)


@pytest.mark.parametrize("params", [PARAMS, FIXED], ids=["k5-7", "k6-fixed"])
def test_component_form_in_plain_jax_matches_reference(build, params):
    sims, commands, periods = cases(params, build, 1)
    consts = pr.Constants.of(params)

    @jax.jit
    def components(sims, commands, periods):
        cmd = tuple(commands[:, i] for i in range(4))
        return pr.unpack(pr.hold_action_components(consts, pr.pack(sims), cmd, periods), sims)

    got = components(sims, commands, periods)
    assert_same_sim(got, reference(params)(sims, commands, periods))


@pytest.mark.parametrize("params", [PARAMS, FIXED], ids=["k5-7", "k6-fixed"])
def test_pallas_kernel_matches_reference(build, params):
    sims, commands, periods = cases(params, build, 2)
    got = jax.jit(lambda s, c, k: pr.hold_action_pallas(params, s, c, k))(sims, commands, periods)
    assert_same_sim(got, reference(params)(sims, commands, periods))


def test_pallas_kernel_of_one_unbatched_env(build):
    sims, commands, periods = cases(PARAMS, build, 3)
    one = jax.tree.map(lambda x: x[1], sims)
    got = jax.jit(lambda s, c, k: pr.hold_action_pallas(PARAMS, s, c, k))(
        one, commands[1], periods[1]
    )
    want = reference(PARAMS)(sims, commands, periods)
    assert_same_sim(got, jax.tree.map(lambda x: x[1], want))


def test_nested_vmap_folds_into_one_kernel(build):
    seeds, envs = 2, 3
    sims, commands, periods = cases(PARAMS, build, 4)
    split = lambda x: x[: seeds * envs].reshape(seeds, envs, *x.shape[1:])
    sims, commands, periods = jax.tree.map(split, (sims, commands, periods))

    def nested(fn):
        return jax.jit(jax.vmap(jax.vmap(fn)))

    pallas = nested(lambda s, c, k: pr.hold_action_pallas(PARAMS, s, c, k))
    want = nested(lambda s, c, k: env.hold_action(PARAMS, s, c, k))(sims, commands, periods)
    assert_same_sim(pallas(sims, commands, periods), want)
    # One pallas_call over all 6 envs (one 32-lane program), not a grid of 1-env programs.
    jaxpr = str(jax.make_jaxpr(pallas)(sims, commands, periods))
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

    obs, new, reward, terminated, truncated, info = run(PARAMS.replace(rollout="pallas"))
    want = run(PARAMS)
    np.testing.assert_allclose(obs, want[0], rtol=RTOL, atol=ATOL)
    np.testing.assert_allclose(reward, want[2], rtol=RTOL, atol=ATOL)
    np.testing.assert_array_equal(terminated, want[3])
    np.testing.assert_array_equal(truncated, want[4])
    np.testing.assert_array_equal(info["cause"], want[5]["cause"])
    assert_same_sim(new.sim, want[1].sim)


def test_traced_params_and_other_backends_are_refused(build):
    sim = build.sim(PARAMS, (0.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="pure-JAX path"):
        jax.jit(lambda p: pr.hold_action_pallas(p, sim, jnp.zeros(4), 5))(PARAMS)
    with pytest.raises(ValueError, match="analytic"):
        pr.Constants.of(PARAMS.replace(backend="mjx"))
    with pytest.raises(ValueError, match="rollout"):
        EnvParams(rollout="cuda")
    with pytest.raises(ValueError, match="analytic"):
        EnvParams(rollout="pallas", backend="mjx")


def test_kernel_lowers_to_triton_for_cuda(build):
    """Every primitive of the kernel has a Pallas Triton lowering rule and the block
    shapes are legal: the CUDA lowering (TTIR, no PTX) runs on the CPU."""
    sims, commands, periods = cases(PARAMS, build, 7)
    fn = jax.jit(lambda s, c, k: pr.hold_action_pallas(PARAMS, s, c, k, interpret=False))
    text = fn.trace(sims, commands, periods).lower(lowering_platforms=("cuda",)).as_text()
    assert text.count("stablehlo.custom_call") == 1
    assert "triton" in text
