"""Agents: losses against hand-computed values, TD targets against an independent NumPy
forward pass, the update schedule (policy delay, hard target copy, Polyak convention)
and the gradient paths between critic, actor and representation."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from tiny_runs import assert_trees_close

from jaxogn.agents import losses, make_agent
from jaxogn.agents.base import polyak
from jaxogn.agents.dqn import linear_epsilon
from jaxogn.agents.networks import tanh_gaussian_sample
from jaxogn.config import AgentConfig, ReprConfig
from jaxogn.methods import REPRS

OBS, ACT, BATCH = 6, 4, 5


# ---- losses on fixed tiny batches ------------------------------------------------------
def test_huber_matches_hand_values():
    np.testing.assert_allclose(losses.huber(jnp.array([0.5, 2.0, -3.0])), [0.125, 1.5, 2.5])


def test_dqn_target_and_huber_loss():
    y = losses.dqn_target(
        jnp.array([[1.0, 3.0], [2.0, -1.0]]), jnp.array([1.0, 0.5]), jnp.array([False, True]), 0.9
    )
    np.testing.assert_allclose(y, [3.7, 0.5], rtol=1e-6)
    loss = losses.dqn_loss(jnp.array([[1.0, 2.0], [0.0, 4.0]]), jnp.array([1, 0]), y)
    # errors -1.7 (linear part: 1.7 - 0.5) and -0.5 (quadratic part: 0.125)
    np.testing.assert_allclose(loss, (1.2 + 0.125) / 2, rtol=1e-6)


def test_td3_target_twin_min_and_clipped_noise():
    y = losses.td3_target(
        jnp.array([[1.0, 2.0], [3.0, 0.0]]), jnp.array([0.0, 1.0]), jnp.array([False, False]), 0.5
    )
    np.testing.assert_allclose(y, [0.5, 1.0])
    # huge noise std: every perturbation is clipped to exactly +-noise_clip
    a = losses.smoothed_target_action(jnp.zeros((64, 4)), jax.random.PRNGKey(0), 1e6, 0.5)
    np.testing.assert_allclose(jnp.abs(a), 0.5)
    a = losses.smoothed_target_action(jnp.full((64, 4), 0.9), jax.random.PRNGKey(1), 1e6, 0.5)
    np.testing.assert_allclose(np.unique(a), [0.4, 1.0], rtol=1e-6)


def test_twin_mse_scales():
    q, y = jnp.array([[1.0, 2.0], [3.0, 4.0]]), jnp.array([1.0, 1.0])
    np.testing.assert_allclose(losses.twin_mse(q, y, 1.0), 0.5 + 6.5)
    np.testing.assert_allclose(losses.twin_mse(q, y, 0.5), 3.5)


def test_sac_entropy_terms():
    q = jnp.array([[1.0, 2.0], [3.0, 0.0]])
    logp = jnp.array([-1.0, 2.0])
    y = losses.sac_target(q, logp, 0.5, jnp.zeros(2), jnp.array([False, True]), 1.0)
    np.testing.assert_allclose(y, [1.0 + 0.5, 0.0])
    np.testing.assert_allclose(losses.sac_actor_loss(q, logp, 0.5), (-1.5 + 1.0) / 2)
    np.testing.assert_allclose(
        losses.alpha_loss(0.3, logp, -4.0), -0.3 * (-5.0 - 2.0) / 2, rtol=1e-6
    )


def test_tanh_gaussian_log_prob_matches_change_of_variables():
    mean = jnp.array([[0.3, -1.0], [2.0, 0.0]])
    log_std = jnp.array([[-0.5, 0.2], [0.0, -1.0]])
    key = jax.random.PRNGKey(3)
    action, logp = tanh_gaussian_sample(mean, log_std, key)
    u = np.asarray(mean) + np.exp(np.asarray(log_std)) * np.asarray(
        jax.random.normal(key, mean.shape)
    )
    std = np.exp(np.asarray(log_std, np.float64))
    gauss = -0.5 * ((u - mean) / std) ** 2 - np.log(std) - 0.5 * np.log(2 * np.pi)
    expected = np.sum(gauss - np.log(1 - np.tanh(u) ** 2), axis=-1)
    np.testing.assert_allclose(action, np.tanh(u), rtol=1e-5)
    np.testing.assert_allclose(logp, expected, rtol=1e-4, atol=1e-4)


def test_epsilon_schedule():
    cfg = AgentConfig.defaults("dqn")
    got = [float(linear_epsilon(cfg, p)) for p in (0.0, 0.05, 0.1, 0.5)]
    np.testing.assert_allclose(got, [1.0, 0.525, 0.05, 0.05], rtol=1e-6)


def test_polyak_is_sb3_convention():
    out = polyak({"w": jnp.ones(3)}, {"w": jnp.zeros(3)}, 0.005)
    np.testing.assert_allclose(out["w"], 0.005)


# ---- agents: TD targets against a NumPy forward pass ---------------------------------
def _mlp_numpy(tree, x, activation, index=None):
    """Forward pass of ``jaxogn.nn.MLP`` params in float64 NumPy."""
    layers = sorted(tree, key=lambda n: int(n.split("_")[1]))
    for i, name in enumerate(layers):
        k = np.asarray(tree[name]["kernel"], np.float64)
        b = np.asarray(tree[name]["bias"], np.float64)
        if index is not None:
            k, b = k[index], b[index]
        x = x @ k + b
        if i < len(layers) - 1:
            x = activation(x)
    return x


def relu(x):
    return np.maximum(x, 0.0)


def _batch(key, discrete):
    ks = jax.random.split(key, 5)
    action = (
        jax.random.randint(ks[1], (BATCH,), 0, 9)
        if discrete
        else jax.random.uniform(ks[1], (BATCH, ACT), minval=-1, maxval=1)
    )
    return {
        "obs": jax.random.normal(ks[0], (BATCH, OBS)),
        "action": action,
        "reward": jax.random.normal(ks[2], (BATCH,)),
        "next_obs": jax.random.normal(ks[3], (BATCH, OBS)),
        "terminated": jnp.array([False, True, False, False, True]),
    }


def _agent(algo, repr_kind="none", **agent_overrides):
    cfg = AgentConfig.defaults(algo, repr_kind != "none")
    cfg = AgentConfig(**{**cfg.__dict__, "hidden": (8, 8), **agent_overrides})
    rep = ReprConfig(
        **{
            **ReprConfig.defaults(repr_kind).__dict__,
            "hidden_dim": 16,
            "latent_dim": 4,
            "model_hidden_dim": 16,
        }
    )
    return make_agent(cfg, rep, OBS, 9 if algo == "dqn" else ACT)


def test_dqn_td_target_against_numpy():
    agent = _agent("dqn")
    state = agent.init(jax.random.PRNGKey(0))
    batch = _batch(jax.random.PRNGKey(1), True)
    y = agent.algo.td_target(
        state.params, state.target, batch["next_obs"], batch, None, agent.config.gamma
    )
    q_next = _mlp_numpy(
        state.target["critic"]["params"]["MLP_0"], np.asarray(batch["next_obs"], np.float64), relu
    )
    expected = np.asarray(batch["reward"]) + 0.99 * (
        1 - np.asarray(batch["terminated"])
    ) * q_next.max(-1)
    np.testing.assert_allclose(y, expected, rtol=1e-4, atol=1e-5)


def test_td3_td_target_against_numpy():
    agent = _agent("td3", target_noise=0.2, target_noise_clip=0.5)
    state = agent.init(jax.random.PRNGKey(0))
    batch = _batch(jax.random.PRNGKey(2), False)
    key = jax.random.PRNGKey(7)
    y = agent.algo.td_target(
        state.params, state.target, batch["next_obs"], batch, key, agent.config.gamma
    )
    z = np.asarray(batch["next_obs"], np.float64)
    a = np.tanh(_mlp_numpy(state.target["actor"]["params"]["MLP_0"], z, relu))
    noise = np.clip(0.2 * np.asarray(jax.random.normal(key, a.shape)), -0.5, 0.5)
    a = np.clip(a + noise, -1, 1)
    twin = state.target["critic"]["params"]["twin"]["MLP_0"]
    q = np.stack([_mlp_numpy(twin, np.concatenate([z, a], -1), relu, i)[:, 0] for i in (0, 1)])
    expected = np.asarray(batch["reward"]) + 0.99 * (1 - np.asarray(batch["terminated"])) * q.min(0)
    np.testing.assert_allclose(y, expected, rtol=1e-4, atol=1e-5)


def test_twin_critics_are_independent():
    agent = _agent("td3")
    state = agent.init(jax.random.PRNGKey(0))
    k = state.params["critic"]["params"]["twin"]["MLP_0"]["Dense_0"]["kernel"]
    assert k.shape[0] == 2 and not np.allclose(k[0], k[1])


# ---- the update schedule ------------------------------------------------------------------
def _changed(a, b):
    return not all(
        np.array_equal(x, y) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True)
    )


def test_td3_policy_delay_and_delayed_targets():
    agent = _agent("td3")
    state = agent.init(jax.random.PRNGKey(0))
    batch = _batch(jax.random.PRNGKey(1), False)
    update = jax.jit(agent.update)
    s1, _ = update(state, batch, jax.random.PRNGKey(2), 0)
    assert _changed(state.params["critic"], s1.params["critic"])
    assert not _changed(state.params["actor"], s1.params["actor"])
    assert not _changed(state.target["critic"], s1.target["critic"])
    s2, _ = update(s1, batch, jax.random.PRNGKey(3), 1)
    assert _changed(s1.params["actor"], s2.params["actor"])
    # targets moved by Polyak with tau = 0.005 towards the new online params
    expected = polyak(s2.params["critic"], s1.target["critic"], 0.005)
    for got, want in zip(
        jax.tree.leaves(s2.target["critic"]), jax.tree.leaves(expected), strict=True
    ):
        np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-7)


def test_dqn_hard_target_copy_period():
    agent = _agent("dqn", target_update_interval=10)
    state = agent.init(jax.random.PRNGKey(0))
    state, _ = jax.jit(agent.update)(
        state, _batch(jax.random.PRNGKey(1), True), jax.random.PRNGKey(2), 0
    )
    assert _changed(state.params["critic"], state.target["critic"])
    hook = jax.jit(agent.on_iteration)
    assert not _changed(state.target, hook(state, 7).target)
    copied = hook(state, 20).target["critic"]
    assert not _changed(copied, state.params["critic"])


def test_sac_updates_temperature_every_step():
    agent = _agent("sac")
    state = agent.init(jax.random.PRNGKey(0))
    s1, m = jax.jit(agent.update)(
        state, _batch(jax.random.PRNGKey(1), False), jax.random.PRNGKey(2), 0
    )
    assert _changed(state.params["actor"], s1.params["actor"])
    assert float(s1.params["log_alpha"]) != float(state.params["log_alpha"])
    assert np.isclose(float(m["alpha"]), 1.0)


@pytest.mark.parametrize("kind", REPRS)
def test_static_and_selected_actor_schedules_equal_the_cond(kind):
    """TD3's delayed actor step scheduled three ways by ``update`` (a ``lax.cond`` on
    the update index, a static Python bool, a traced select) gives the same state and
    metrics, where the step is left out and where it is due, with every representation.
    The fused loop uses the static form and, on unaligned schedules, the select."""
    agent = _agent("td3", kind)
    state = agent.init(jax.random.PRNGKey(0))
    batch = _batch(jax.random.PRNGKey(1), False)
    by_cond = jax.jit(agent.update)
    by_static = jax.jit(agent.update, static_argnums=4)
    for index, due in ((0, False), (1, True)):
        key = jax.random.PRNGKey(2 + index)
        want = by_cond(state, batch, key, index)
        assert _changed(state.params["actor"], want[0].params["actor"]) == due
        assert_trees_close(want, by_static(state, batch, key, index, due), 1e-5)
        assert_trees_close(want, by_cond(state, batch, key, index, jnp.bool_(due)), 1e-5)


# ---- gradient paths with a representation --------------------------------------------------
@pytest.mark.parametrize(
    "algo,kind", [("td3", "amelpred-sto"), ("sac", "amelpred-det"), ("td3", "ni"), ("sac", "spr")]
)
def test_actor_loss_sends_no_gradient_into_encoder(algo, kind):
    agent = _agent(algo, kind)
    state = agent.init(jax.random.PRNGKey(0))
    obs = _batch(jax.random.PRNGKey(1), False)["obs"]

    def actor_loss_of_repr(online):
        z = agent.repr.actor_features(online, state.target["repr"], obs)
        return agent.algo.actor_loss(state.params["actor"], state.params, z, jax.random.PRNGKey(2))[
            0
        ]

    grads = jax.grad(actor_loss_of_repr)(state.params["repr"])
    assert all(np.all(g == 0) for g in jax.tree.leaves(grads))


@pytest.mark.parametrize("algo,kind", [("td3", "amelpred-sto"), ("dqn", "amelpred-det")])
def test_critic_loss_trains_the_encoder(algo, kind):
    agent = _agent(algo, kind)
    state = agent.init(jax.random.PRNGKey(0))
    batch = _batch(jax.random.PRNGKey(1), algo == "dqn")
    y = jnp.ones(BATCH)

    def critic_loss_of_repr(online):
        z, _, _ = agent.repr.forward(
            online,
            state.target["repr"],
            batch["obs"],
            batch["action"],
            batch["next_obs"],
            jax.random.PRNGKey(2),
        )
        return agent.algo.critic_loss(state.params["critic"], z, batch["action"], y)[0]

    grads = jax.grad(critic_loss_of_repr)(state.params["repr"])
    assert any(np.any(g != 0) for g in jax.tree.leaves(grads["encoder"]))


def test_batched_orthogonal_init_draws_the_same_matrices_as_one_by_one():
    import flax.linen as nn

    from jaxogn.nn import orthogonal

    keys = jax.random.split(jax.random.PRNGKey(0), 3)
    batched = jax.jit(jax.vmap(lambda k: orthogonal(2.0)(k, (6, 4))))(keys)
    single = jnp.stack([nn.initializers.orthogonal(2.0)(k, (6, 4)) for k in keys])
    np.testing.assert_array_equal(batched, single)
    np.testing.assert_allclose(
        jnp.einsum("bij,bik->bjk", batched, batched),
        4.0 * np.broadcast_to(np.eye(4), (3, 4, 4)),
        atol=1e-5,
    )
