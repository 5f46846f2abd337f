"""``jaxogn.make("OGN-v0")`` in gymnax's interface: signatures, the 5-tuple, gymnax's
auto-reset, the spaces, and a PureJaxRL-style PPO, written here against that interface
alone, that learns to beat a random policy on an easy task."""

from __future__ import annotations

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

import jaxogn

#: One target 0.8 m to the left of the start (the UAV faces +x), 5 s episodes.
EASY = dict(targets=[[0.0, 0.8, 1.0]], episode_time=5.0)


@pytest.fixture(scope="module")
def made():
    return jaxogn.make("OGN-v0", **EASY)


def test_make_gives_gymnax_env_and_params(made):
    env, params = made
    assert env.default_params is params and env.name == "OGN-v0"
    assert env.observation_space(params).shape == (18,)
    space = env.action_space(params)
    assert space.shape == (4,) and space.low == -1.0 and space.high == 1.0
    assert env.num_actions == 4
    action = space.sample(jax.random.PRNGKey(0))
    assert action.shape == (4,) and bool(space.contains(action))
    tc, tc_params = jaxogn.make("OGN-TC-v0")
    assert tc.observation_space(tc_params).shape != (18,)
    discrete, d_params = jaxogn.make("OGN-v0", action_type="discrete")
    assert discrete.action_space(d_params).n == 9
    with pytest.raises(ValueError, match="unknown env id"):
        jaxogn.make("CartPole-v1")
    with pytest.raises(ValueError, match="unknown OGN field"):
        jaxogn.make("OGN-v0", not_a_field=1)


def test_step_is_gymnax_5_tuple_with_auto_reset(made):
    env, params = made
    obs, state = env.reset(jax.random.PRNGKey(0), params)
    step = jax.jit(env.step)
    key = jax.random.PRNGKey(1)
    ends = 0
    for _ in range(40):  # 5 s episodes of about 0.2 s steps: at least one ends
        key, k = jax.random.split(key)
        out = step(k, state, jnp.array([0.0, 0.0, 0.0, 0.0]), params)
        assert len(out) == 5
        obs, state, reward, done, info = out
        assert reward.shape == () and done.dtype == jnp.bool_
        assert bool(done) == bool(info["terminated"] | info["truncated"])
        if bool(done):
            ends += 1
            assert float(state.time) == 0.0 and int(state.steps) == 0  # a new episode
            assert not np.allclose(obs, info["final_observation"])
        else:
            np.testing.assert_array_equal(obs, info["final_observation"])
    assert ends >= 1


class ActorCritic(nn.Module):
    """PureJaxRL's continuous actor-critic: tanh MLPs, a state-free log std."""

    action_dim: int

    @nn.compact
    def __call__(self, x):
        a = nn.tanh(nn.Dense(64)(x))
        mean = nn.Dense(self.action_dim, kernel_init=nn.initializers.orthogonal(0.01))(a)
        log_std = self.param("log_std", nn.initializers.constant(-0.5), (self.action_dim,))
        v = nn.tanh(nn.Dense(64)(x))
        return mean, log_std, nn.Dense(1)(v)[..., 0]


NUM_ENVS, NUM_STEPS, UPDATES, EPOCHS = 16, 32, 40, 4
GAMMA, LAMBDA, CLIP = 0.99, 0.95, 0.2


def log_prob(mean, log_std, action):
    return jnp.sum(-0.5 * ((action - mean) / jnp.exp(log_std)) ** 2 - log_std, axis=-1)


def make_train(env, params):
    """PPO as PureJaxRL writes it: ``vmap``ped reset/step with gymnax's signatures,
    ``lax.scan`` rollouts, GAE, clipped surrogate; (key) -> trained network params."""
    net = ActorCritic(env.action_space(params).shape[0])
    tx = optax.chain(optax.clip_by_global_norm(0.5), optax.adam(3e-3))

    def train(key):
        key, init_key, reset_key = jax.random.split(key, 3)
        weights = net.init(init_key, jnp.zeros(env.observation_space(params).shape))
        opt = tx.init(weights)
        obs, state = jax.vmap(env.reset, in_axes=(0, None))(
            jax.random.split(reset_key, NUM_ENVS), params
        )

        def env_step(carry, _):
            weights, obs, state, key = carry
            key, act_key, step_key = jax.random.split(key, 3)
            mean, log_std, value = net.apply(weights, obs)
            action = mean + jnp.exp(log_std) * jax.random.normal(act_key, mean.shape)
            next_obs, state, reward, done, info = jax.vmap(env.step, in_axes=(0, 0, 0, None))(
                jax.random.split(step_key, NUM_ENVS), state, action, params
            )
            transition = (obs, action, log_prob(mean, log_std, action), value, reward, done)
            return (weights, next_obs, state, key), transition

        def update(carry, _):
            weights, opt, obs, state, key = carry
            (weights, obs, state, key), batch = jax.lax.scan(
                env_step, (weights, obs, state, key), None, NUM_STEPS
            )
            b_obs, b_act, b_logp, b_value, b_reward, b_done = batch
            last_value = net.apply(weights, obs)[2]

            def gae(next_adv_value, t):
                adv, next_value = next_adv_value
                value, reward, done = t
                delta = reward + GAMMA * next_value * (1 - done) - value
                adv = delta + GAMMA * LAMBDA * (1 - done) * adv
                return (adv, value), adv

            _, advantages = jax.lax.scan(
                gae,
                (jnp.zeros(NUM_ENVS), last_value),
                (b_value, b_reward, b_done.astype(jnp.float32)),
                reverse=True,
            )
            returns = advantages + b_value
            advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)

            def loss(w):
                mean, log_std, value = net.apply(w, b_obs)
                ratio = jnp.exp(log_prob(mean, log_std, b_act) - b_logp)
                surrogate = jnp.minimum(
                    ratio * advantages, jnp.clip(ratio, 1 - CLIP, 1 + CLIP) * advantages
                )
                return -surrogate.mean() + 0.5 * ((value - returns) ** 2).mean()

            for _ in range(EPOCHS):
                grads = jax.grad(loss)(weights)
                updates, opt = tx.update(grads, opt)
                weights = optax.apply_updates(weights, updates)
            return (weights, opt, obs, state, key), None

        (weights, *_), _ = jax.lax.scan(update, (weights, opt, obs, state, key), None, UPDATES)
        return weights

    return net, train


def first_episode_return(env, params, policy, key, n=64, steps=40):
    """Mean return of the first episode of ``n`` envs under ``policy(key, obs)``."""
    keys = jax.random.split(key, n)
    obs, state = jax.vmap(env.reset, in_axes=(0, None))(keys, params)

    def body(carry, key):
        obs, state, total, ended = carry
        act_key, step_key = jax.random.split(key)
        obs, state, reward, done, _ = jax.vmap(env.step, in_axes=(0, 0, 0, None))(
            jax.random.split(step_key, n), state, policy(act_key, obs), params
        )
        return (obs, state, total + jnp.where(ended, 0.0, reward), ended | done), None

    start = (obs, state, jnp.zeros(n), jnp.zeros(n, bool))
    (_, _, total, ended), _ = jax.lax.scan(body, start, jax.random.split(key, steps))
    assert bool(ended.all())
    return float(total.mean())


def test_purejaxrl_style_ppo_beats_a_random_policy(made):
    env, params = made
    net, train = make_train(env, params)
    weights = jax.jit(train)(jax.random.PRNGKey(0))
    space = env.action_space(params)

    def trained(key, obs):
        return jnp.clip(net.apply(weights, obs)[0], -1.0, 1.0)

    def random(key, obs):
        return jax.vmap(space.sample)(jax.random.split(key, obs.shape[0]))

    key = jax.random.PRNGKey(7)
    learned = first_episode_return(env, params, trained, key)
    baseline = first_episode_return(env, params, random, key)
    assert learned > baseline + 3.0, (learned, baseline)
