"""Faithfulness to the authors' code (sb3-srl) where it changes results: DQN's target
encoder moves only with the hard target-Q copy; AmelPredSto's target features are a
sample; the diagnostics the Sto investigation needs are logged."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxogn.agents import make_agent
from jaxogn.agents.registry import make_representation
from jaxogn.config import AgentConfig, ReprConfig

OBS, BATCH = 6, 16


def _batch(key, discrete):
    k = jax.random.split(key, 4)
    action = (
        jax.random.randint(k[1], (BATCH,), 0, 9)
        if discrete
        else jax.random.uniform(k[1], (BATCH, 4), minval=-1, maxval=1)
    )
    return {
        "obs": jax.random.uniform(k[0], (BATCH, OBS), minval=-1, maxval=1),
        "action": action,
        "reward": jax.random.normal(k[2], (BATCH,)),
        "next_obs": jax.random.uniform(k[3], (BATCH, OBS), minval=-1, maxval=1),
        "terminated": jnp.zeros(BATCH, bool),
    }


def _small(kind, **kw):
    return dataclasses.replace(
        ReprConfig.defaults(kind), hidden_dim=32, latent_dim=8, model_hidden_dim=32, **kw
    )


def _small_agent(algo, representation: ReprConfig, action_dim: int):
    """A one-env agent with 16-unit nets and the test batch, composing ``representation``."""
    cfg = dataclasses.replace(AgentConfig.defaults(algo, True), hidden=(16,), batch_size=BATCH)
    return make_agent(cfg, representation, OBS, action_dim, 1)


def _equal(a, b):
    return all(
        np.array_equal(x, y) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True)
    )


@pytest.mark.parametrize("kind", ["amelpred-det", "amelpred-sto"])
def test_dqn_target_encoder_is_one_snapshot_with_the_target_q(kind):
    agent = _small_agent("dqn", _small(kind), 9)
    every = 10
    agent = dataclasses.replace(agent, algo=dataclasses.replace(agent.algo, target_every=every))
    state = agent.init(jax.random.PRNGKey(0))
    update, hook = jax.jit(agent.update), jax.jit(agent.on_iteration)
    frozen = state.target["repr"]
    for it in range(1, 2 * every + 1):
        state, _ = update(state, _batch(jax.random.PRNGKey(it), True), jax.random.PRNGKey(99), it)
        state = hook(state, it)
        online_encoder = {"encoder": state.params["repr"]["encoder"]}
        if it % every == 0:
            # right after a copy: target encoder == online encoder, target Q == online Q
            assert _equal(state.target["repr"], online_encoder)
            assert _equal(state.target["critic"], state.params["critic"])
            frozen = state.target["repr"]
        else:
            # between copies the target encoder does not move (the online one does)
            assert _equal(state.target["repr"], frozen)
            assert not _equal(online_encoder, frozen)


def test_td3_target_encoder_still_follows_by_polyak():
    agent = _small_agent("td3", _small("amelpred-det"), 4)
    state = agent.init(jax.random.PRNGKey(0))
    new, _ = jax.jit(agent.update)(
        state, _batch(jax.random.PRNGKey(1), False), jax.random.PRNGKey(2), 0
    )
    tau = 0.999
    want = jax.tree.map(
        lambda o, t: tau * o + (1 - tau) * t,
        new.params["repr"]["encoder"],
        state.target["repr"]["encoder"],
    )
    for got, w in zip(
        jax.tree.leaves(new.target["repr"]["encoder"]), jax.tree.leaves(want), strict=True
    ):
        np.testing.assert_allclose(got, w, rtol=1e-5, atol=1e-6)


def test_sto_target_features_sample_and_match_the_sampled_distribution():
    rep = make_representation(_small("amelpred-sto"), OBS, 4, False)
    params = rep.init(jax.random.PRNGKey(0))
    obs = jax.random.uniform(jax.random.PRNGKey(1), (3, OBS), minval=-1, maxval=1)
    feats = jax.jit(jax.vmap(lambda k: rep.target_features(params.online, params.target, obs, k)))
    draws = np.asarray(feats(jax.random.split(jax.random.PRNGKey(2), 4000)))  # (K, 3, 8)
    assert not np.allclose(draws[0], draws[1])  # the output varies with the key
    # Independent expectation: E[tanh(mu + sigma eps)] by NumPy Monte Carlo from the
    # target encoder's own (mu, sigma).
    mu, sigma = (np.asarray(x, float) for x in rep._distribution(params.target, obs))
    eps = np.random.default_rng(0).standard_normal((20000, *mu.shape))
    expected = np.tanh(mu + sigma * eps)
    se = np.sqrt(expected.var(0) / 20000 + draws.var(0) / draws.shape[0])
    assert np.all(np.abs(draws.mean(0) - expected.mean(0)) < 5 * se + 1e-6)
    np.testing.assert_allclose(draws.std(0), expected.std(0), rtol=0.1, atol=1e-3)
    # the actor sees the same kind of feature
    actor = rep.actor_features(params.online, params.target, obs, jax.random.PRNGKey(5))
    assert not np.allclose(actor, np.tanh(mu), atol=1e-4)


def test_sto_mean_targets_are_an_option():
    rep = make_representation(_small("amelpred-sto", target_sample=False), OBS, 4, False)
    params = rep.init(jax.random.PRNGKey(0))
    obs = jax.random.uniform(jax.random.PRNGKey(1), (3, OBS), minval=-1, maxval=1)
    mu, _ = rep._distribution(params.target, obs)
    for k in range(3):
        z = rep.target_features(params.online, params.target, obs, jax.random.PRNGKey(k))
        np.testing.assert_array_equal(z, jnp.tanh(mu))


def test_sto_knobs_from_the_run_hparams_equal_the_config_they_stand_for():
    """A sweep traces min_std and target_sample as run hparams: the hparams path must
    give what a run configured with those values gives, and sigma keeps its floor."""
    base = make_representation(_small("amelpred-sto"), OBS, 4, False)
    params = base.init(jax.random.PRNGKey(0))
    obs = jax.random.uniform(jax.random.PRNGKey(1), (5, OBS), minval=-1, maxval=1)
    key = jax.random.PRNGKey(3)
    for min_std, sample in [(0.25, True), (0.25, False), (1e-5, False)]:
        hp = {"repr_min_std": jnp.float32(min_std), "repr_target_sample": jnp.float32(sample)}
        alone = make_representation(
            _small("amelpred-sto", min_std=min_std, target_sample=sample), OBS, 4, False
        )
        _, sigma = alone._distribution(params.target, obs)
        assert float(jnp.min(sigma)) >= np.float32(min_std)
        np.testing.assert_allclose(
            base.target_features(params.online, params.target, obs, key, hp),
            alone.target_features(params.online, params.target, obs, key),
            rtol=1e-6,
            atol=1e-7,
        )
    # the floor shifts sigma by exactly the difference of the two floors
    hp = {"repr_min_std": jnp.float32(0.25), "repr_target_sample": jnp.float32(1)}
    low = base._distribution(params.target, obs)[1]
    high = base._distribution(params.target, obs, hp)[1]
    np.testing.assert_allclose(high - low, 0.25 - 1e-5, rtol=1e-5)


def test_sto_update_logs_the_diagnostics():
    agent = _small_agent("td3", _small("amelpred-sto"), 4)
    state = agent.init(jax.random.PRNGKey(0))
    _, m = jax.jit(agent.update)(
        state, _batch(jax.random.PRNGKey(1), False), jax.random.PRNGKey(2), 1
    )
    for name in (
        "repr_sigma",
        "repr_sigma_min",
        "repr_kl",
        "repr_z_abs",
        "repr_z_saturated",
        "grad_norm_encoder_critic",
        "grad_norm_encoder_repr",
    ):
        assert np.isfinite(float(m[name])), name
    assert 0.0 <= float(m["repr_z_saturated"]) <= 1.0
    assert float(m["repr_sigma_min"]) <= float(m["repr_sigma"])
    assert float(m["repr_kl"]) == pytest.approx(float(m["repr_loss"]))
    assert float(m["grad_norm_encoder_critic"]) > 0 and float(m["grad_norm_encoder_repr"]) > 0


def test_joint_gradient_is_the_sum_of_the_two_losses_gradients():
    """The two pulled-back gradients add up to the gradient of the joint loss."""
    agent = _small_agent("sac", _small("amelpred-det", coef=0.7), 4)
    state = agent.init(jax.random.PRNGKey(0))
    batch = _batch(jax.random.PRNGKey(1), False)

    def losses(critic, online):
        z, r_loss, _ = agent.repr.forward(
            online, state.target["repr"], batch["obs"], batch["action"], batch["next_obs"], None
        )
        q_loss, _ = agent.algo.critic_loss(critic, z, batch["action"], batch["reward"])
        return (q_loss, r_loss), {}

    critic, online = state.params["critic"], state.params["repr"]
    g_c, g_o, m = agent._joint_grads(losses, critic, online, 0.7)
    joint = lambda c, o: (lambda out: out[0] + 0.7 * out[1])(losses(c, o)[0])
    w_c, w_o = jax.grad(joint, argnums=(0, 1))(critic, online)
    for got, want in zip(jax.tree.leaves((g_c, g_o)), jax.tree.leaves((w_c, w_o)), strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)
    # each logged encoder norm is that of its own loss's gradient, taken alone
    for i, name in enumerate(("grad_norm_encoder_critic", "grad_norm_encoder_repr")):
        alone = jax.grad(lambda o, i=i: losses(critic, o)[0][i])(online)["encoder"]
        norm = np.sqrt(sum(np.sum(np.square(g)) for g in jax.tree.leaves(alone)))
        assert float(m[name]) == pytest.approx(float(norm), rel=1e-5)
