"""The one agent interface: an algorithm (DQN, TD3, SAC) composed with a representation.

    agent = make_agent(agent_config, repr_config, obs_dim, action_dim, discrete)
    state = agent.init(key)
    action = agent.act(state, obs, key, progress, explore)
    state, metrics = agent.update(state, batch, key, update_index)
    state = agent.on_iteration(state, iteration)

One update (the paper's joint optimisation):
1. TD target from the target networks on the target encoder's ``z'`` (no gradient).
2. One backward pass of ``critic_loss(z) + coef * repr_loss`` updates critic, encoder,
   transition and projection (``z``: online encoder, with gradient); the target
   encoder then moves by Polyak averaging.
3. When the algorithm's schedule says so (TD3: every ``policy_delay`` updates; SAC:
   every update), the actor (and SAC's temperature) update on the representation's
   detached actor features, then the actor/critic targets move by Polyak averaging.

Every counter that gates work (``update_index``, ``iteration``) is unbatched, so under
``vmap`` over seeds each ``lax.cond`` stays a real branch.

The per-run hyperparameters (``HPARAMS``: learning rates, Polyak rates, the
representation loss weight, gamma) are leaves of ``AgentState.hparams``, not constants
of the program, so runs with different values share one compiled program (a sweep).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import jax
import jax.numpy as jnp
import optax
from flax import struct

from jaxogn.agents.optim import adam, apply
from jaxogn.config import AgentConfig, ReprConfig, hparam_table, hparams_of
from jaxogn.flat import polyak
from jaxogn.nn import orthogonal_unit_init, torch_linear_init
from jaxogn.representations.base import Representation


@struct.dataclass
class AgentState:
    """Parameters, targets, optimiser states and hyperparameters of one seed.

    ``params`` has ``critic`` (DQN: the Q-network), ``repr`` (online representation),
    and per algorithm ``actor`` and ``log_alpha``; ``target`` has ``critic``, ``repr``
    and TD3's ``actor``; ``opt_state`` one entry per optimised group; ``hparams`` the
    ``HPARAMS`` as float32 scalars.
    """

    params: dict
    target: dict
    opt_state: dict
    hparams: dict


class Algorithm(Protocol):
    """What an algorithm module supplies (see ``dqn``, ``td3``, ``sac``).

    Attributes:
        config: its settings.
        discrete: whether it acts in a discrete action space.
        has_actor: whether it has an actor (TD3, SAC), trained by its ``actor_steps``:
            (parameter group, loss) pairs the agent applies in order, each loss
            ``(group params, params, z, key, metrics so far) -> (loss, metrics)``.
        actor_period: updates per actor step (TD3's policy delay, SAC 1; None: no actor).
        soft_targets: parameter groups whose targets move by Polyak after an actor step.
        eval_groups: parameter groups the evaluation policy runs (the cost table's
            count; of a twin critic, the first).
    """

    config: AgentConfig
    discrete: bool
    has_actor: bool
    actor_period: int | None
    soft_targets: tuple[str, ...]
    eval_groups: tuple[str, ...]

    @classmethod
    def make(cls, config: AgentConfig, action_dim: int, num_envs: int) -> Algorithm: ...
    def export_head(self, graph, params: dict) -> None: ...
    def init(self, key, z_dim: int) -> tuple[dict, dict]: ...
    def optimisers(self, hparams: dict) -> dict[str, optax.GradientTransformation]: ...
    def act(self, params: dict, z, key, progress, explore: bool): ...
    def td_target(self, params: dict, target: dict, z_next, batch: dict, key, gamma): ...
    def critic_loss(self, critic, z, action, target) -> tuple[Any, dict]: ...
    def actor_due(self, update_index): ...
    def actor_steps(self) -> tuple[tuple[str, Any], ...]: ...
    def hard_target_due(self, iteration): ...


def gradient_gate(x, keep):
    """``x`` whose gradient is multiplied by ``keep`` (1: passes, 0: stopped, like
    ``stop_gradient``); the value is ``x`` exactly."""
    frozen = jax.lax.stop_gradient(x)
    return frozen + keep * (x - frozen)


def select(pred, new, old):
    """``new`` where the scalar ``pred`` holds, else ``old``, leaf by leaf (a masked
    update without a conditional: both sides are computed)."""
    return jax.tree.map(lambda n, o: jnp.where(pred, n, o), new, old)


@dataclass(frozen=True)
class Agent:
    """An ``Algorithm`` with a ``Representation``; all methods are pure."""

    algo: Algorithm
    repr: Representation
    repr_config: ReprConfig

    @property
    def config(self) -> AgentConfig:
        return self.algo.config

    def _optimisers(self, hparams: dict) -> dict[str, optax.GradientTransformation]:
        """The algorithm's optimisers and the representation's (its own rate)."""
        return {**self.algo.optimisers(hparams), "repr": adam(hparams["repr_lr"])}

    def init(self, key, hparams: dict | None = None) -> AgentState:
        """Fresh parameters, targets (copies) and optimiser states; ``hparams`` (name
        -> scalar, every ``HPARAMS`` name) default to the configs' values."""
        hparams = hparams_of(self.config, self.repr_config) if hparams is None else hparams
        names = hparam_table()
        if set(hparams) != set(names):
            raise ValueError(f"hparams must name {sorted(names)}, got {sorted(hparams)}")
        hparams = {name: jnp.asarray(hparams[name], jnp.float32) for name in names}
        k_algo, k_repr = jax.random.split(key)
        k_authors = jax.random.fold_in(key, 1)
        params, target = self.algo.init(k_algo, self.repr.latent_dim)
        rp = self.repr.init(k_repr)
        params = select(
            hparams["authors_init"] > 0.5,
            self._authors_init(k_authors, {**params, "repr": rp.online}),
            {**params, "repr": rp.online},
        )
        # every target starts as a copy of its online parameters
        target = {name: params[name] for name in target}
        target["repr"] = {name: params["repr"][name] for name in rp.target}
        opt_state = {name: tx.init(params[name]) for name, tx in self._optimisers(hparams).items()}
        return AgentState(params=params, target=target, opt_state=opt_state, hparams=hparams)

    @staticmethod
    def _authors_init(key, params: dict) -> dict:
        """``params`` redrawn as the authors' code initialises them (``authors_init``):
        the representation's Dense layers orthogonal with gain 1 and zero biases, the
        actor's and critic's as PyTorch's ``nn.Linear``; scalars (SAC's log alpha) kept."""
        k_repr, k_rest = jax.random.split(key)
        out = {"repr": orthogonal_unit_init(k_repr, params["repr"])}
        for i, (name, group) in enumerate(params.items()):
            if name != "repr":
                nets = isinstance(group, dict)
                out[name] = (
                    torch_linear_init(jax.random.fold_in(k_rest, i), group) if nets else group
                )
        return out

    def act(self, state: AgentState, obs, key, progress, explore: bool):
        """Actions for a batch of observations (N, obs_dim).

        ``progress`` in [0, 1] is the fraction of training done (DQN's epsilon);
        ``explore=False`` gives the deterministic evaluation policy.
        """
        k_enc, k_act = jax.random.split(key)
        z = self.repr.encode(state.params["repr"], obs, k_enc if explore else None, state.hparams)
        return self.algo.act(state.params, z, k_act, progress, explore)

    def update(self, state: AgentState, batch: dict, key, update_index, actor_due=None):
        """One gradient step on ``batch`` (obs, action, reward, next_obs, terminated).

        ``actor_due`` schedules the actor step (TD3's policy delay): None decides from
        ``update_index`` with a ``lax.cond``; a Python bool includes or leaves out the
        step statically (a loop that knows its schedule); a traced bool computes the
        step and keeps it only where due (``select``, no conditional). All three give
        the same result.
        """
        k_target, k_repr, k_actor = jax.random.split(key, 3)
        params, target, opt_state, hp = state.params, state.target, state.opt_state, state.hparams
        txs = self._optimisers(hp)
        z_next = self.repr.target_features(
            params["repr"], target["repr"], batch["next_obs"], jax.random.fold_in(k_target, 1), hp
        )
        y = self.algo.td_target(params, target, z_next, batch, k_target, hp["gamma"])

        def losses(critic, online):
            z, r_loss, r_metrics = self.repr.forward(
                online, target["repr"], batch["obs"], batch["action"], batch["next_obs"], k_repr, hp
            )
            z = gradient_gate(z, hp["repr_critic_grad"])
            q_loss, q_metrics = self.algo.critic_loss(critic, z, batch["action"], y)
            r_metrics = {
                k if k.startswith("repr") else f"repr_{k}": v for k, v in r_metrics.items()
            }
            metrics = {**q_metrics, **r_metrics, "repr_loss": r_loss, "critic_loss": q_loss}
            return (q_loss, r_loss), metrics

        g_critic, g_repr, metrics = self._joint_grads(
            losses, params["critic"], params["repr"], hp["repr_coef"]
        )
        critic, opt_critic = apply(txs["critic"], g_critic, opt_state["critic"], params["critic"])
        online, opt_repr = apply(txs["repr"], g_repr, opt_state["repr"], params["repr"])
        params = {**params, "critic": critic, "repr": online}
        opt_state = {**opt_state, "critic": opt_critic, "repr": opt_repr}
        if self.repr_target_follows_online:
            # a delayed target encoder (``repr_target_delayed``) moves with the actor step
            tau = hp["repr_tau"] * (1.0 - hp["repr_target_delayed"])
            target = {**target, "repr": self.repr.update_target(online, target["repr"], tau)}
        state = state.replace(params=params, target=target, opt_state=opt_state)
        if self.algo.has_actor:
            state, actor_metrics = self._actor_step(state, batch, k_actor, update_index, actor_due)
            metrics = {**metrics, **actor_metrics}
        return state, metrics

    def _joint_grads(self, losses, critic, online, coef):
        """Gradients of ``critic_loss + coef * repr_loss`` (the paper's joint step).

        With an encoder, one linearisation is pulled back for both losses at once (a
        ``vmap`` over the cotangents (1, 0) and (0, 1): one batched backward pass, not
        two), so each loss's gradient is known apart (summed after) and the encoder's
        gradient norms from the critic loss and from the representation loss are logged
        (``grad_norm_encoder_critic``, ``grad_norm_encoder_repr``); without one, a
        single backward pass of the sum.
        """
        if "encoder" not in online:

            def joint(c, o):
                (q_loss, r_loss), metrics = losses(c, o)
                return q_loss + coef * r_loss, metrics

            (_, metrics), grads = jax.value_and_grad(joint, argnums=(0, 1), has_aux=True)(
                critic, online
            )
            return *grads, metrics
        _, pullback, metrics = jax.vjp(losses, critic, online, has_aux=True)
        cotangents = (jnp.array([1.0, 0.0]), jnp.array([0.0, 1.0]))
        g_critic, g_online = jax.vmap(pullback)(cotangents)
        per_loss = lambda tree, i: jax.tree.map(lambda g: g[i], tree)
        metrics = {
            **metrics,
            "grad_norm_encoder_critic": optax.global_norm(per_loss(g_online["encoder"], 0)),
            "grad_norm_encoder_repr": optax.global_norm(per_loss(g_online["encoder"], 1)),
        }
        combined = lambda tree: jax.tree.map(lambda g: g[0] + coef * g[1], tree)
        return combined(g_critic), combined(g_online), metrics

    @property
    def repr_target_follows_online(self) -> bool:
        """Whether the target encoder moves by Polyak after every gradient step; with
        hard-copied targets (DQN) it is refreshed with the target Q-network instead, so
        target encoder and target Q stay one snapshot (the authors' dqn_srl)."""
        return self.algo.soft_targets != ()

    def _actor_step(self, state: AgentState, batch, key, update_index, due):
        """Actor (+ SAC's temperature) step and the soft target updates, on schedule."""
        z = self.repr.actor_features(
            state.params["repr"],
            state.target["repr"],
            batch["obs"],
            jax.random.fold_in(key, 1),
            state.hparams,
        )
        txs = self._optimisers(state.hparams)

        def step(state: AgentState):
            params, opt_state, metrics = dict(state.params), dict(state.opt_state), {}
            for group, loss in self.algo.actor_steps():
                grads, m = jax.grad(loss, has_aux=True)(params[group], params, z, key, metrics)
                params[group], opt_state[group] = apply(
                    txs[group], grads, opt_state[group], params[group]
                )
                metrics = {**metrics, **m}
            hp, soft = state.hparams, self.algo.soft_targets
            # every soft target moves at one rate: one Polyak step over all their buffers
            moved = polyak(
                {n: params[n] for n in soft}, {n: state.target[n] for n in soft}, hp["tau"]
            )
            target = {**state.target, **moved}
            if self.repr.has_target:
                tau = hp["repr_tau"] * hp["repr_target_delayed"]
                repr_target = self.repr.update_target(params["repr"], target["repr"], tau)
                target = {**target, "repr": repr_target}
            return state.replace(params=params, target=target, opt_state=opt_state), metrics

        def skip(state: AgentState):
            shapes = jax.eval_shape(step, state)[1]
            return state, jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), shapes)

        if due is None:
            return jax.lax.cond(self.algo.actor_due(update_index), step, skip, state)
        if isinstance(due, bool):
            return step(state) if due else skip(state)
        return select(due, step(state), skip(state))

    def on_iteration(self, state: AgentState, iteration) -> AgentState:
        """Per env-iteration hook: hard target copies when due (DQN every N env steps;
        the target encoder with them), as a select (no conditional)."""
        due = self.algo.hard_target_due(iteration)
        if due is None:
            return state
        params, target, tau = state.params, state.target, state.hparams["tau"]
        copied = {"critic": polyak(params["critic"], target["critic"], tau)}
        if not self.repr_target_follows_online:
            copied["repr"] = {k: params["repr"][k] for k in target["repr"]}
        return state.replace(
            target={**target, **select(due, copied, {k: target[k] for k in copied})}
        )
