"""Loss functions and TD targets of DQN, TD3 and SAC, on plain arrays.

Shapes: ``B`` batch, ``A`` action size. Twin-critic values are stacked ``(2, B)``.
Bootstrapping uses ``1 - terminated`` (never ``truncated``). Conventions follow
Stable-Baselines3 so that results compare with the paper.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def huber(x, delta: float = 1.0):
    """Elementwise Huber loss (PyTorch's smooth L1 with ``beta = delta``)."""
    absx = jnp.abs(x)
    return jnp.where(absx < delta, 0.5 * x * x / delta, absx - 0.5 * delta)


def bootstrap(reward, terminated, gamma, next_value):
    """``r + gamma (1 - terminated) V'``, (B,)."""
    return reward + gamma * (1.0 - terminated.astype(jnp.float32)) * next_value


def dqn_target(q_next_target, reward, terminated, gamma):
    """DQN target from the target network's next Q-values (B, num_actions)."""
    return bootstrap(reward, terminated, gamma, jnp.max(q_next_target, axis=-1))


def dqn_loss(q, action, target):
    """Mean Huber loss of ``Q(z, a)`` against the (fixed) target; q (B, num_actions)."""
    q_a = jnp.take_along_axis(q, action[:, None].astype(jnp.int32), axis=-1)[:, 0]
    return jnp.mean(huber(q_a - jax.lax.stop_gradient(target)))


def smoothed_target_action(action, key, noise: float, noise_clip: float):
    """TD3 target policy smoothing: ``clip(a + clip(N(0, noise), +-noise_clip), -1, 1)``."""
    eps = jnp.clip(noise * jax.random.normal(key, action.shape), -noise_clip, noise_clip)
    return jnp.clip(action + eps, -1.0, 1.0)


def td3_target(q_next, reward, terminated, gamma):
    """Clipped double-Q target ``r + gamma (1 - d) min(Q1', Q2')``; q_next (2, B)."""
    return bootstrap(reward, terminated, gamma, jnp.min(q_next, axis=0))


def sac_target(q_next, logp_next, alpha, reward, terminated, gamma):
    """Soft target ``r + gamma (1 - d) (min(Q1', Q2') - alpha log pi(a'|s'))``."""
    return bootstrap(reward, terminated, gamma, jnp.min(q_next, axis=0) - alpha * logp_next)


def twin_mse(q, target, scale: float = 1.0):
    """``scale * sum_i mean((Q_i - y)^2)`` over both critics (TD3: 1, SAC: 0.5)."""
    return scale * jnp.sum(jnp.mean((q - jax.lax.stop_gradient(target)[None]) ** 2, axis=-1))


def td3_actor_loss(q1):
    """Deterministic policy gradient loss ``-mean Q1(z, pi(z))``."""
    return -jnp.mean(q1)


def sac_actor_loss(q, logp, alpha):
    """``mean(alpha log pi - min(Q1, Q2))`` with reparameterised actions; q (2, B)."""
    return jnp.mean(alpha * logp - jnp.min(q, axis=0))


def alpha_loss(log_alpha, logp, target_entropy):
    """Entropy temperature loss ``-mean(log_alpha (log pi + target_entropy))``."""
    return -jnp.mean(log_alpha * jax.lax.stop_gradient(logp + target_entropy))
