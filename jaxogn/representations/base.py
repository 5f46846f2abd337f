"""The interface every representation implements, and the identity representation.

Parameters live in ``ReprParams(online, target)``: ``online`` holds the trained modules
(``encoder``, ``transition``, and ``projection`` / ``prediction`` where the kind has
them), ``target`` the Polyak copies (``encoder``, plus ``projection`` for SPR).
A representation is static (hashable, never traced): the agents compose one, whatever
the algorithm.
"""

from __future__ import annotations

import dataclasses
import numbers
from typing import ClassVar

import flax.linen as nn
import jax
import jax.numpy as jnp
from flax import struct

from jaxogn.config import ConfigError, ReprConfig
from jaxogn.flat import polyak


@struct.dataclass
class ReprParams:
    """online: trained modules by name; target: Polyak copies by name (both {} for
    'none')."""

    online: dict
    target: dict


@dataclasses.dataclass(frozen=True)
class Representation:
    """A state representation the agent composes (static: hashable, never traced).

    This base class is the identity ('none'): z = obs, no parameters, zero loss.
    Subclasses declare their modules (``_modules``), which of them have a target copy
    (``_target_names``), how the encoder features are computed (``_embed``) and the
    representation loss (``_forward``).

    Attributes:
        config: the representation settings.
        obs_dim: observation size n.
        action_dim: continuous action size, or number of discrete actions.
        discrete: discrete actions (ints) enter the transition one-hot.
    """

    config: ReprConfig
    obs_dim: int
    action_dim: int
    discrete: bool

    _target_names: ClassVar[tuple[str, ...]] = ()

    def __post_init__(self):
        c = self.config
        sizes = {
            "obs_dim": self.obs_dim,
            "action_dim": self.action_dim,
            "latent_dim": c.latent_dim,
            "hidden_dim": c.hidden_dim,
            "model_hidden_dim": c.model_hidden_dim,
        }
        for name, value in sizes.items():
            if not (
                isinstance(value, numbers.Integral) and not isinstance(value, bool) and value > 0
            ):
                raise ConfigError(f"{name} must be a positive integer, got {value!r}")

    @property
    def latent_dim(self) -> int:
        """Size of z (the critic's and actor's feature size)."""
        return self.obs_dim

    @property
    def has_target(self) -> bool:
        """Whether it keeps target copies (a target encoder)."""
        return bool(self._target_names)

    # ---- what subclasses declare

    def _modules(self) -> dict[str, tuple[nn.Module, int]]:
        """Online modules by name, each with its input size."""
        return {}

    def _embed(
        self, params: dict, obs: jnp.ndarray, key: jax.Array | None, hparams: dict | None = None
    ) -> jnp.ndarray:
        """Encoder features of obs (..., n) -> (..., latent) from a params dict
        (online or target) holding ``encoder``; key None = deterministic."""
        return obs

    def _forward(self, online, target, obs, action, next_obs, key, hparams=None):
        """(z, loss, extra metrics) from validated (B, n) obs and (B, |A|) float actions."""
        return obs, jnp.zeros((), obs.dtype), {}

    #: The online modules an evaluation policy runs (the cost table's count).
    eval_modules: ClassVar[tuple[str, ...]] = ()

    def export_encoder(self, graph, encoder: dict) -> None:
        """Append the layers of ``encode(..., key=None)`` to an export graph
        (``jaxogn.export.PolicyGraph``) from the encoder's params (NumPy); none here."""

    def _apply(self, name: str, params: dict, x):
        """Apply module ``name`` with ``params[name]``."""
        return self._modules()[name][0].apply({"params": params[name]}, x)

    # ---- the interface

    def init(self, key: jax.Array) -> ReprParams:
        """Initialise every online module; the targets start as copies (own buffers)."""
        modules = self._modules()
        keys = jax.random.split(key, len(modules))
        online = {
            name: module.init(k, jnp.zeros((1, in_dim)))["params"]
            for (name, (module, in_dim)), k in zip(modules.items(), keys, strict=True)
        }
        target = {name: jax.tree.map(jnp.copy, online[name]) for name in self._target_names}
        return ReprParams(online=online, target=target)

    def encode(
        self,
        online: dict,
        obs: jnp.ndarray,
        key: jax.Array | None = None,
        hparams: dict | None = None,
    ) -> jnp.ndarray:
        """Acting features from the online encoder: obs (..., n) -> z (..., latent).
        key None -> deterministic (Sto: tanh(mu)); a key -> Sto samples tanh(mu + sigma eps).

        ``hparams``: the run's ``AgentState.hparams`` (traced in a sweep); the kinds that
        read one (AmelPredSto: ``repr_min_std``, ``repr_target_sample``) fall back to
        ``config`` without it. Every method below takes it the same way."""
        return self._embed(online, self._check_obs(obs, "obs"), key, hparams)

    def forward(
        self,
        online: dict,
        target: dict,
        obs: jnp.ndarray,
        action: jnp.ndarray,
        next_obs: jnp.ndarray,
        key: jax.Array | None,
        hparams: dict | None = None,
    ) -> tuple[jnp.ndarray, jnp.ndarray, dict]:
        """One pass for the agent's joint loss over a batch.

        obs, next_obs: (B, n); action: (B, |A|) float, or (B,) int when discrete.
        Returns z (B, latent) for the critic, differentiable w.r.t. ``online``; the
        representation loss (scalar, not multiplied by ``config.coef``; no gradient into
        ``target``); scalar metrics ``repr_loss``, ``repr_z_std`` (mean over latent dims
        of z's batch std, a collapse check), for learned kinds ``repr_z_abs`` (mean |z|)
        and ``repr_z_saturated`` (fraction of |z| > 0.99), and kind-specific ones.
        """
        obs = self._check_obs(obs, "obs")
        next_obs = self._check_obs(next_obs, "next_obs")
        if obs.ndim != 2 or next_obs.shape != obs.shape:
            raise ValueError(
                f"forward needs obs and next_obs of one shape (B, {self.obs_dim}), "
                f"got {obs.shape} and {next_obs.shape}"
            )
        a = self._action_input(action, obs.shape[0], obs.dtype)
        z, loss, extra = self._forward(online, target, obs, a, next_obs, key, hparams)
        metrics = {"repr_loss": loss, "repr_z_std": jnp.mean(jnp.std(z, axis=0)), **extra}
        if self._target_names:
            metrics["repr_z_abs"] = jnp.mean(jnp.abs(z))
            metrics["repr_z_saturated"] = jnp.mean((jnp.abs(z) > 0.99).astype(jnp.float32))
        return z, loss, metrics

    def target_features(
        self,
        online: dict,
        target: dict,
        obs: jnp.ndarray,
        key: jax.Array | None = None,
        hparams: dict | None = None,
    ) -> jnp.ndarray:
        """TD-target features: the target encoder's z, no gradient; deterministic here
        (AmelPredSto draws a sample with ``key``)."""
        obs = self._check_obs(obs, "obs")
        return jax.lax.stop_gradient(self._embed(target, obs, None, hparams))

    def actor_features(
        self,
        online: dict,
        target: dict,
        obs: jnp.ndarray,
        key: jax.Array | None = None,
        hparams: dict | None = None,
    ) -> jnp.ndarray:
        """The actor's input, no gradient: the target encoder's z (as the TD targets)."""
        return self.target_features(online, target, obs, key, hparams)

    def update_target(self, online: dict, target: dict, tau) -> dict:
        """Polyak, SB3 convention: target <- (1 - tau) target + tau online; ``tau`` is
        the run's ``repr_tau`` (``AgentState.hparams``, traced in a sweep)."""
        return polyak({k: online[k] for k in target}, target, tau)

    # ---- input checks (shapes are static, so these run once at trace time)

    def _check_obs(self, obs, name: str) -> jnp.ndarray:
        obs = jnp.asarray(obs)
        if obs.ndim == 0 or obs.shape[-1] != self.obs_dim:
            raise ValueError(f"{name} has shape {obs.shape}; expected (..., {self.obs_dim})")
        return obs

    def _action_input(self, action, batch: int, dtype) -> jnp.ndarray:
        """(B,) int -> one-hot (B, |A|) when discrete; (B, |A|) float otherwise."""
        action = jnp.asarray(action)
        if self.discrete:
            if action.shape != (batch,) or not jnp.issubdtype(action.dtype, jnp.integer):
                raise ValueError(
                    f"discrete actions must be integers of shape ({batch},), "
                    f"got {action.dtype} {action.shape}"
                )
            return jax.nn.one_hot(action, self.action_dim, dtype=dtype)
        if action.shape != (batch, self.action_dim):
            raise ValueError(
                f"actions have shape {action.shape}; expected ({batch}, {self.action_dim})"
            )
        return action.astype(dtype)


@dataclasses.dataclass(frozen=True)
class LatentRepresentation(Representation):
    """A learned representation: z has ``config.latent_dim`` features."""

    eval_modules: ClassVar[tuple[str, ...]] = ("encoder",)

    @property
    def latent_dim(self) -> int:
        return self.config.latent_dim

    def export_encoder(self, graph, encoder):
        """A learned kind declares its encoder's layers; ``NotImplementedError`` here."""
        raise NotImplementedError(f"no export for representation {self.config.kind!r}")

    def _embed(self, params, obs, key, hparams=None):
        return self._apply("encoder", params, obs)
