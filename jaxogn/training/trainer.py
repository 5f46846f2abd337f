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

The run axis: ``make_train(config, sweep=..., mesh=...)`` trains every point of a
hyperparameter sweep (``jaxogn.training.sweep``) times ``num_seeds`` seeds; run ``p * S + i`` is
point p's seed i and uses ``split(PRNGKey(seed), S)[i]``, the key of seed i of the
separate run. The axis is sharded over ``mesh`` (``jaxogn.training.distributed``) and padded to
a multiple of its device count with runs of keys ``split(PRNGKey(seed), S + P)[S:]``;
chunk logs and evaluation results hold the real runs only (replicated, for the host).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from functools import cached_property

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from jax.sharding import Mesh

from jaxogn import replay
from jaxogn.agents import Agent, AgentState, make_agent
from jaxogn.config import HPARAMS, TrainConfig, hparams_of
from jaxogn.env import EnvParams
from jaxogn.envs import wrappers
from jaxogn.envs.wrappers import AutoResetState
from jaxogn.task.params import make_task
from jaxogn.training import distributed
from jaxogn.training.evaluate import run_episodes
from jaxogn.training.sweep import expand as sweep_points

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
    """All runs (leading axis of ``seeds``: sweep points x seeds, then padding) and the
    shared iteration counter."""

    seeds: SeedState
    iteration: jnp.ndarray


def env_params(config: TrainConfig) -> EnvParams:
    """The env of a run: observation, backend, action type and targets."""
    return EnvParams(
        task=make_task(config.task),
        observation=config.observation,
        backend=config.backend,
        action_type="discrete" if config.method_id.discrete else "continuous",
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
    """Pure functions of one configuration (see module docstring).

    Attributes:
        config: the configuration (``num_seeds`` seeds per sweep point).
        env, agent: built from it (static).
        points: (label, config) per sweep point; one unlabelled point without a sweep.
        mesh: the devices of the run axis.
    """

    config: TrainConfig
    env: EnvParams
    agent: Agent
    points: tuple[tuple[str, TrainConfig], ...]
    mesh: Mesh

    # ---- the run axis -----------------------------------------------------------------
    @property
    def num_runs(self) -> int:
        """Real runs: sweep points x seeds."""
        return len(self.points) * self.config.num_seeds

    @property
    def padded_runs(self) -> int:
        """Length of the run axis: ``num_runs`` up to a multiple of the device count."""
        return distributed.padded(self.num_runs, self.mesh)

    def point_runs(self, point: int) -> slice:
        """The runs of sweep point ``point`` (its seeds in order)."""
        s = self.config.num_seeds
        return slice(point * s, (point + 1) * s)

    def run_keys(self, key):
        """Raw key data of every run (padded_runs, 2): seed i of each point uses
        ``split(key, S)[i]``; padding runs ``split(key, S + P)[S:]``."""
        s, pad = self.config.num_seeds, self.padded_runs - self.num_runs
        keys = jnp.tile(jax.random.split(key, s), (len(self.points), 1))
        return jnp.concatenate([keys, jax.random.split(key, s + pad)[s:]])

    def run_hparams(self) -> dict[str, np.ndarray]:
        """Every run's ``HPARAMS`` (padded_runs,) float32; padding takes point 0's."""
        values = [hparams_of(c.agent, c.repr) for _, c in self.points]
        per_run = [v for v in values for _ in range(self.config.num_seeds)]
        per_run += [values[0]] * (self.padded_runs - self.num_runs)
        return {n: np.asarray([v[n] for v in per_run], np.float32) for n in HPARAMS}

    @property
    def state_sharding(self) -> TrainState:
        """Shardings of the state: runs split over the mesh, the counter replicated."""
        return TrainState(
            seeds=distributed.run_sharding(self.mesh),
            iteration=distributed.replicated(self.mesh),
        )

    def abstract_state(self, runs: int | None = None) -> TrainState:
        """Shapes, dtypes and shardings (``jax.ShapeDtypeStruct`` leaves) of this
        trainer's state, or, given ``runs``, of a state of ``runs`` runs replicated on
        every device (to restore a checkpoint saved with another layout)."""
        shape = jax.eval_shape(self._init, jax.random.PRNGKey(0))
        whole = distributed.replicated(self.mesh)
        if runs is None:
            runs, sharding = self.padded_runs, distributed.run_sharding(self.mesh)
        else:
            sharding = whole
        seeds = jax.tree.map(
            lambda x: jax.ShapeDtypeStruct((runs, *x.shape[1:]), x.dtype, sharding=sharding),
            shape.seeds,
        )
        iteration = jax.ShapeDtypeStruct((), shape.iteration.dtype, sharding=whole)
        return TrainState(seeds=seeds, iteration=iteration)

    def _real(self, tree):
        """The real runs of a run-axis pytree, replicated (small outputs for the host)."""
        tree = jax.tree.map(lambda x: x[: self.num_runs], tree)
        return jax.lax.with_sharding_constraint(tree, distributed.replicated(self.mesh))

    # ---- initialisation -------------------------------------------------------------
    def init_seed(self, key, hparams: dict | None = None) -> SeedState:
        """A fresh run of one seed from raw key data ``key`` (2,) uint32 with its
        ``HPARAMS`` (default: the config's)."""
        k_agent, k_env, k_run = jax.random.split(key, 3)
        agent = self.agent.init(k_agent, hparams)
        obs, env_state = jax.vmap(wrappers.reset, in_axes=(0, None))(
            jax.random.split(k_env, self.config.num_envs), self.env
        )
        example = self._transition(
            obs[0], self._random_actions(k_run)[0], jnp.zeros(()), obs[0], jnp.zeros((), bool)
        )
        buffer = replay.init(self.config.buffer_capacity, example)
        return SeedState(agent=agent, buffer=buffer, env=env_state, obs=obs, key=k_run)

    def _init(self, key) -> TrainState:
        seeds = jax.vmap(self.init_seed)(self.run_keys(key), self.run_hparams())
        state = TrainState(seeds=seeds, iteration=jnp.zeros((), jnp.int32))
        return jax.lax.with_sharding_constraint(state, self.state_sharding)

    def init(self, key=None) -> TrainState:
        """Every run's fresh state (jitted, created sharded); seed ``i`` of each point
        uses ``split(key, num_seeds)[i]`` with ``key = PRNGKey(config.seed)`` by default."""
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
        end = iters[-1] + 1
        logs = {
            "losses": jax.tree.map(lambda x: _masked_mean(x, updated), out["losses"]),
            "episodes": jnp.sum(out["done"], axis=(0, 2)),
            "episode_return": _masked_mean(out["episode_return"], out["done"], (0, 2)),
            "episode_success": _masked_mean(out["episode_success"], out["done"], (0, 2)),
        }
        logs = self._real(logs)
        logs["updates"] = updates_before(self.config, end) - updates_before(
            self.config, state.iteration
        )
        return TrainState(seeds=seeds, iteration=end), logs

    # ---- evaluation ---------------------------------------------------------------------
    def _evaluate(self, state: TrainState) -> dict:
        TRACE_COUNTS["evaluate"] += 1

        def one(seed: SeedState):
            def policy(obs):
                return self.agent.act(seed.agent, obs, jax.random.PRNGKey(0), 1.0, False)

            key = jax.random.fold_in(seed.key, state.iteration)
            return run_episodes(self.env, policy, key, self.config.eval_trials)

        return self._real(jax.vmap(one)(state.seeds))

    # ---- selecting runs (resume on another layout, one point of a sweep) ----------------
    def _take_runs(self, state: TrainState, runs: tuple[int, ...]) -> TrainState:
        index = np.asarray(runs + runs[:1] * (self.padded_runs - len(runs)))
        return TrainState(
            seeds=jax.tree.map(lambda x: x[index], state.seeds), iteration=state.iteration
        )

    def take_runs(self, state: TrainState, runs) -> TrainState:
        """This trainer's state from runs ``runs`` (its ``num_runs`` real runs, in order)
        of a state of any layout; padding runs are copies of the first."""
        runs = tuple(int(r) for r in runs)
        if len(runs) != self.num_runs:
            raise ValueError(f"take_runs needs {self.num_runs} runs, got {len(runs)}")
        fn = jax.jit(self._take_runs, static_argnums=1, out_shardings=self.state_sharding)
        return fn(state, runs)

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
        return jax.jit(self._init, out_shardings=self.state_sharding)

    @cached_property
    def chunk(self):
        """Jitted ``_chunk``: the state keeps its sharding, the logs are replicated
        (donates the state on accelerators)."""
        donate = (0,) if jax.default_backend() != "cpu" else ()
        shardings = (self.state_sharding, distributed.replicated(self.mesh))
        return jax.jit(self._chunk, donate_argnums=donate, out_shardings=shardings)

    @cached_property
    def evaluate(self):
        """Jitted ``_evaluate`` (results of the real runs, replicated)."""
        return jax.jit(self._evaluate, out_shardings=distributed.replicated(self.mesh))


def make_train(
    config: TrainConfig, *, sweep: dict[str, list[float]] | None = None, mesh: Mesh | None = None
) -> Trainer:
    """Validate ``config`` (and every point of ``sweep``, see ``jaxogn.training.sweep``) and build
    the trainer (no compilation happens here).

    Args:
        sweep: hyperparameter name -> values, trained side by side in one program.
        mesh: devices of the run axis (``distributed.make_mesh``); default: the default
            device alone.
    """
    points = sweep_points(config, sweep)
    params = env_params(config)
    agent = make_agent(
        config.agent, config.repr, params.obs_dim, params.action_dim, config.num_envs
    )
    mesh = distributed.default_mesh() if mesh is None else mesh
    return Trainer(config=config, env=params, agent=agent, points=points, mesh=mesh)
