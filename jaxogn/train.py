"""The compiled, seed-parallel train loop.

    trainer = make_train(config)
    state = trainer.init()                      # one pytree: every seed's run
    state, logs = trainer.chunk(state)          # one jitted lax.scan of env iterations
    results = trainer.evaluate(state)           # the 24 x trials protocol, every seed

or, as one pure function, ``trainer.train(key)`` (chunks and evaluations, jittable).

One env iteration of one seed: act on ``num_envs`` envs (uniform random actions until
``learning_starts`` transitions), step them with auto-reset, add the transitions to the
seed's replay buffer, run the DQN target hook, and, when due, ``gradient_steps``
updates. Seeds are a ``vmap`` axis of the state; the iteration counter is unbatched and
shared, so every gate (learning starts, train frequency, policy delay, target copies)
is a real ``lax.cond`` under ``vmap``.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from functools import cached_property

import jax
import jax.numpy as jnp
from flax import struct

from jaxogn import replay, wrappers
from jaxogn.agents import Agent, AgentState, make_agent
from jaxogn.config import TrainConfig, validate
from jaxogn.env import EnvParams
from jaxogn.evaluate import run_episodes
from jaxogn.task import make_task
from jaxogn.wrappers import AutoResetState

#: How many times each jitted function body was traced (the compile-once contract).
TRACE_COUNTS: Counter = Counter()


@struct.dataclass
class SeedState:
    """One seed's run. ``key`` is raw uint32 key data (checkpoint-friendly)."""

    agent: AgentState
    buffer: replay.ReplayBuffer
    env: AutoResetState
    obs: jnp.ndarray
    key: jnp.ndarray


@struct.dataclass
class TrainState:
    """All seeds (leading axis of ``seeds``) and the shared iteration counter."""

    seeds: SeedState
    iteration: jnp.ndarray


def env_params(config: TrainConfig) -> EnvParams:
    """The env of a run: observation, backend, action type and targets."""
    return EnvParams(
        task=make_task(config.task),
        observation=config.observation,
        backend=config.backend,
        action_type="discrete" if config.agent.algo == "dqn" else "continuous",
    )


def updates_before(config: TrainConfig, iteration):
    """Gradient updates done before env iteration ``iteration`` (closed form)."""
    freq = config.agent.train_freq
    first = -(-config.learning_starts // config.num_envs)
    first = -(-first // freq) * freq
    calls = jnp.maximum(0, (iteration - first + freq - 1) // freq)
    return calls * config.agent.gradient_steps


def _masked_mean(values, mask, axis=0):
    mask = mask.astype(jnp.float32)
    return jnp.sum(values * mask, axis) / jnp.maximum(jnp.sum(mask, axis), 1.0)


@dataclass(frozen=True)
class Trainer:
    """Pure functions of one configuration (see module docstring)."""

    config: TrainConfig
    env: EnvParams
    agent: Agent

    # ---- initialisation -------------------------------------------------------------
    def init_seed(self, key) -> SeedState:
        """A fresh run of one seed from raw key data ``key`` (2,) uint32."""
        k_agent, k_env, k_run = jax.random.split(key, 3)
        agent = self.agent.init(k_agent)
        obs, env_state = jax.vmap(wrappers.reset, in_axes=(0, None))(
            jax.random.split(k_env, self.config.num_envs), self.env
        )
        example = self._transition(
            obs[0], self._random_actions(k_run)[0], jnp.zeros(()), obs[0], jnp.zeros((), bool)
        )
        buffer = replay.init(self.config.buffer_capacity, example)
        return SeedState(agent=agent, buffer=buffer, env=env_state, obs=obs, key=k_run)

    def _init(self, key) -> TrainState:
        seeds = jax.vmap(self.init_seed)(jax.random.split(key, self.config.num_seeds))
        return TrainState(seeds=seeds, iteration=jnp.zeros((), jnp.int32))

    def init(self, key=None) -> TrainState:
        """Every seed's fresh run (jitted); seed ``i`` uses ``split(key)[i]`` with
        ``key = PRNGKey(config.seed)`` by default."""
        key = jax.random.PRNGKey(self.config.seed) if key is None else key
        return self._jit_init(key)

    # ---- one env iteration ------------------------------------------------------------
    @staticmethod
    def _transition(obs, action, reward, next_obs, terminated) -> dict:
        return {
            "obs": obs,
            "action": action,
            "reward": reward.astype(jnp.float32),
            "next_obs": next_obs,
            "terminated": terminated,
        }

    def _random_actions(self, key):
        n = self.config.num_envs
        if self.env.discrete:
            return jax.random.randint(key, (n,), 0, self.env.action_dim)
        return jax.random.uniform(key, (n, self.env.action_dim), minval=-1.0, maxval=1.0)

    def _update(self, agent: AgentState, buffer, key, iteration):
        """``gradient_steps`` updates on fresh batches; returns mean metrics."""
        base = updates_before(self.config, iteration)

        def one(agent, inputs):
            g, k = inputs
            batch = replay.sample(buffer, k, self.config.agent.batch_size)
            return self.agent.update(agent, batch, k, base + g)

        steps = self.config.agent.gradient_steps
        agent, logs = jax.lax.scan(one, agent, (jnp.arange(steps), jax.random.split(key, steps)))
        return agent, jax.tree.map(lambda x: jnp.mean(x, 0), logs)

    def _iteration(self, seed: SeedState, iteration):
        cfg = self.config
        key, k_act, k_env, k_upd = jax.random.split(seed.key, 4)
        progress = iteration * cfg.num_envs / cfg.total_steps
        actions = jax.lax.cond(
            iteration * cfg.num_envs < cfg.learning_starts,
            lambda: self._random_actions(k_act),
            lambda: self.agent.act(seed.agent, seed.obs, k_act, progress, True),
        )
        obs, env_state, reward, term, trunc, info = jax.vmap(
            wrappers.step, in_axes=(0, 0, 0, None)
        )(jax.random.split(k_env, cfg.num_envs), seed.env, actions, self.env)
        buffer = replay.add(
            seed.buffer,
            self._transition(seed.obs, actions, reward, info["final_observation"], term),
        )
        agent = self.agent.on_iteration(seed.agent, iteration)
        learn = (iteration * cfg.num_envs >= cfg.learning_starts) & (
            iteration % cfg.agent.train_freq == 0
        )
        zeros = jax.tree.map(
            lambda s: jnp.zeros(s.shape, s.dtype),
            jax.eval_shape(self._update, agent, buffer, k_upd, iteration)[1],
        )
        agent, logs = jax.lax.cond(
            learn,
            lambda: self._update(agent, buffer, k_upd, iteration),
            lambda: (agent, zeros),
        )
        done = term | trunc
        out = {
            "updated": learn,
            "losses": logs,
            "done": done,
            "episode_return": info["episode_return"],
            "episode_success": info["episode_success"],
        }
        return SeedState(agent=agent, buffer=buffer, env=env_state, obs=obs, key=key), out

    # ---- a chunk ------------------------------------------------------------------------
    def _chunk(self, state: TrainState):
        TRACE_COUNTS["chunk"] += 1
        step = jax.vmap(self._iteration, in_axes=(0, None))

        iters = state.iteration + jnp.arange(self.config.iterations_per_chunk)
        seeds, out = jax.lax.scan(step, state.seeds, iters)
        updated = out["updated"]
        logs = {
            "losses": jax.tree.map(lambda x: _masked_mean(x, updated), out["losses"]),
            "updates": jnp.sum(out["updated"][:, 0]) * self.config.agent.gradient_steps,
            "episodes": jnp.sum(out["done"], axis=(0, 2)),
            "episode_return": _masked_mean(out["episode_return"], out["done"], (0, 2)),
            "episode_success": _masked_mean(out["episode_success"], out["done"], (0, 2)),
        }
        return TrainState(seeds=seeds, iteration=iters[-1] + 1), logs

    # ---- evaluation ---------------------------------------------------------------------
    def _evaluate(self, state: TrainState) -> dict:
        TRACE_COUNTS["evaluate"] += 1

        def one(seed: SeedState):
            def policy(obs):
                return self.agent.act(seed.agent, obs, jax.random.PRNGKey(0), 1.0, False)

            key = jax.random.fold_in(seed.key, state.iteration)
            return run_episodes(self.env, policy, key, self.config.eval_trials)

        return jax.vmap(one)(state.seeds)

    # ---- the whole run as one pure function ----------------------------------------------
    def train(self, key=None) -> tuple[TrainState, dict, list[dict]]:
        """Every chunk and evaluation of the protocol, as one pure (jittable) function.

        Returns (final state, per-chunk logs stacked on a leading chunk axis,
        evaluation results at ``config.eval_chunks``).
        """
        key = jax.random.PRNGKey(self.config.seed) if key is None else key
        state = self._init(key)
        logs, evals, done = [], [], 0
        for point in sorted({*self.config.eval_chunks, self.config.num_chunks}):
            state, seg = jax.lax.scan(lambda s, _: self._chunk(s), state, None, length=point - done)
            logs.append(seg)
            done = point
            if point in self.config.eval_chunks:
                evals.append(self._evaluate(state))
        return state, jax.tree.map(lambda *x: jnp.concatenate(x), *logs), evals

    # ---- jitted entry points (compiled once per trainer) ---------------------------------
    @cached_property
    def _jit_init(self):
        return jax.jit(self._init)

    @cached_property
    def chunk(self):
        """Jitted ``_chunk`` (donates the state on accelerators)."""
        donate = (0,) if jax.default_backend() != "cpu" else ()
        return jax.jit(self._chunk, donate_argnums=donate)

    @cached_property
    def evaluate(self):
        """Jitted ``_evaluate``."""
        return jax.jit(self._evaluate)


def make_train(config: TrainConfig) -> Trainer:
    """Validate ``config`` and build the trainer (no compilation happens here)."""
    validate(config)
    params = env_params(config)
    agent = make_agent(
        config.agent, config.repr, params.obs_dim, params.action_dim, config.num_envs
    )
    return Trainer(config=config, env=params, agent=agent)
