"""The scripted expert reaches the goal pose of all 24 targets with random reaction times
(k in {5, 6, 7} control periods), each within 20 s of simulated time: the task is
solvable as specified, and success is reachable through the real dynamics and PID."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxogn import env
from jaxogn.env import CAUSE, CAUSES, EnvParams
from jaxogn.envs.expert import expert_action

N_KEYS = 3
MAX_STEPS = 125  # 125 agent steps of >= 0.16 s cover >= 20 s


def test_expert_succeeds_on_all_24_targets_within_20s():
    params = EnvParams()
    n_targets = np.asarray(params.task.targets).shape[0]
    assert n_targets == 24

    def episode(target_index, key):
        """First-episode outcome: (cause index, simulated time at the end, ended)."""
        _, state = env.reset_to_target(params, target_index)

        def body(carry, key):
            state, ended, cause, end_time = carry
            _, new, _, terminated, truncated, info = env.step(
                key, state, expert_action(params, state), params
            )
            done = terminated | truncated
            state = jax.tree.map(lambda a, b: jnp.where(ended, a, b), state, new)
            cause = jnp.where(ended, cause, info["cause"])
            end_time = jnp.where(ended, end_time, new.time)
            return (state, ended | done, cause, end_time), None

        carry = (state, jnp.bool_(False), jnp.int32(0), jnp.float32(0.0))
        _, ended, cause, end_time = jax.lax.scan(body, carry, jax.random.split(key, MAX_STEPS))[0]
        return cause, end_time, ended

    index = jnp.repeat(jnp.arange(n_targets), N_KEYS)
    keys = jax.random.split(jax.random.key(11), n_targets * N_KEYS)
    cause, end_time, ended = map(np.asarray, jax.jit(jax.vmap(episode))(index, keys))
    failures = [
        (int(i), CAUSES[int(c)], float(t))
        for i, c, t, e in zip(np.asarray(index), cause, end_time, ended, strict=True)
        if not e or c != CAUSE["success"] or t > 20.0
    ]
    assert not failures
    assert end_time.max() <= 20.0
