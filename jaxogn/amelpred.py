"""Self-predictive state representations behind one interface the agents compose.

Kinds (``ReprConfig.kind``): 'none' (identity, z = obs), 'amelpred-det' (InfoNCE),
'amelpred-sto' (KL between diagonal Gaussians), and the paper's baselines 'spr'
(vector SPR, normalised L2) and 'ni' (TD3-Ni's ZP loss, squared L2 to the online
encoder under stop-gradient).

Parameters live in ``ReprParams(online, target)``: ``online`` holds the trained modules
(``encoder``, ``transition``, and ``projection`` / ``prediction`` where the kind has
them), ``target`` the Polyak copies (``encoder``, plus ``projection`` for SPR). Every
Dense is ``networks.dense`` (orthogonal kernel, zero bias); hidden layers before an
activation use gain sqrt(2), layers feeding LayerNorm / tanh / an output use gain 1.
LayerNorms use PyTorch's epsilon 1e-5; LeakyReLU uses slope 0.01 (flax and PyTorch).
"""

from __future__ import annotations

import dataclasses
import numbers
from typing import ClassVar

import distrax
import flax.linen as nn
import jax
import jax.numpy as jnp
from flax import struct

from jaxogn.config import CONTINUOUS_ONLY_REPRS, REPRS, ConfigError, ReprConfig
from jaxogn.nn import MLP, dense

#: Norm floor of SPR's normalisation (as SPR's ``F.normalize(..., eps=1e-3)``).
SPR_NORM_EPS = 1e-3
#: Norm floor of InfoNCE's L2 normalisation (only guards an all-zero vector).
INFONCE_NORM_EPS = 1e-8
LAYER_NORM_EPS = 1e-5


# ----------------------------------------------------------------------------- losses


def l2_normalise(x: jnp.ndarray, eps: float) -> jnp.ndarray:
    """``x / max(||x||, eps)`` over the last axis; finite gradient at x = 0."""
    sq = jnp.sum(jnp.square(x), axis=-1, keepdims=True)
    return x * jax.lax.rsqrt(jnp.maximum(sq, eps**2))


def info_nce(
    queries: jnp.ndarray, keys: jnp.ndarray, temperature: float
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """InfoNCE with in-batch negatives; both sides L2-normalised.

    queries, keys: (B, d); the positive key of query i is keys[i]. Logits
    ``q k^T / temperature`` (B, B), labels the diagonal. Returns (mean cross-entropy,
    top-1 accuracy of the positive), both scalars.
    """
    q = l2_normalise(queries, INFONCE_NORM_EPS)
    k = l2_normalise(keys, INFONCE_NORM_EPS)
    logits = q @ k.T / temperature
    log_probs = jax.nn.log_softmax(logits, axis=-1)
    loss = -jnp.mean(jnp.diagonal(log_probs))
    accuracy = jnp.mean(jnp.argmax(logits, axis=-1) == jnp.arange(logits.shape[0]))
    return loss, accuracy


def diagonal_gaussian_kl(
    mu_p: jnp.ndarray, sigma_p: jnp.ndarray, mu_q: jnp.ndarray, sigma_q: jnp.ndarray
) -> jnp.ndarray:
    """KL(N(mu_p, sigma_p) || N(mu_q, sigma_q)) for diagonal Gaussians, summed over the
    last axis: (..., d) -> (...)."""
    p = distrax.MultivariateNormalDiag(mu_p, sigma_p)
    return p.kl_divergence(distrax.MultivariateNormalDiag(mu_q, sigma_q))


def normalised_l2(targets: jnp.ndarray, predictions: jnp.ndarray) -> jnp.ndarray:
    """The spec's SPR loss: 2 sum_d (n(y) - n(y_hat))^2 with n = ``l2_normalise(., 1e-3)``,
    mean over the batch. Equals 4 - 4 cos(y, y_hat) for vectors longer than 1e-3 (twice
    the normalised MSE of SPR's own code). (B, d) -> ()."""
    diff = l2_normalise(targets, SPR_NORM_EPS) - l2_normalise(predictions, SPR_NORM_EPS)
    return 2.0 * jnp.mean(jnp.sum(jnp.square(diff), axis=-1))


def squared_l2(predictions: jnp.ndarray, targets: jnp.ndarray) -> jnp.ndarray:
    """TD3-Ni's ZP loss: sum_d (z_hat - z)^2, mean over the batch. (B, d) -> ()."""
    return jnp.mean(jnp.sum(jnp.square(predictions - targets), axis=-1))


# ---------------------------------------------------------------------------- modules


class Trunk(nn.Module):
    """Dense(hidden) - LeakyReLU - Dense(latent) - LeakyReLU: (..., n) -> (..., latent)."""

    hidden: int
    latent: int

    @nn.compact
    def __call__(self, x: jnp.ndarray) -> jnp.ndarray:
        x = nn.leaky_relu(dense(self.hidden)(x))
        return nn.leaky_relu(dense(self.latent)(x))


class DetEncoder(nn.Module):
    """AmelPredDet (and SPR) encoder: Trunk - Dense(latent) - LayerNorm - tanh.

    (..., n) -> z (..., latent) in (-1, 1).
    """

    hidden: int
    latent: int

    @nn.compact
    def __call__(self, obs: jnp.ndarray) -> jnp.ndarray:
        x = dense(self.latent, 1.0)(Trunk(self.hidden, self.latent)(obs))
        return jnp.tanh(nn.LayerNorm(epsilon=LAYER_NORM_EPS)(x))


class GaussianHead(nn.Module):
    """Dense(2 latent) split into mu and s, each with its own LayerNorm;
    sigma = softplus(s) + min_std. (..., m) -> (mu, sigma), each (..., latent)."""

    latent: int
    min_std: float

    @nn.compact
    def __call__(self, x: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
        mu, s = jnp.split(dense(2 * self.latent, 1.0)(x), 2, axis=-1)
        mu = nn.LayerNorm(epsilon=LAYER_NORM_EPS, name="mu_norm")(mu)
        s = nn.LayerNorm(epsilon=LAYER_NORM_EPS, name="sigma_norm")(s)
        return mu, jax.nn.softplus(s) + self.min_std


class StoEncoder(nn.Module):
    """AmelPredSto encoder: Trunk - GaussianHead over the pre-tanh latent.

    (..., n) -> (mu, sigma), each (..., latent).
    """

    hidden: int
    latent: int
    min_std: float

    @nn.compact
    def __call__(self, obs: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
        return GaussianHead(self.latent, self.min_std)(Trunk(self.hidden, self.latent)(obs))


class Transition(nn.Module):
    """Latent transition on concat(z, a): Dense(hidden) - LeakyReLU - Dense(latent)
    [- LayerNorm] - tanh. (..., latent + |A|) -> (..., latent)."""

    hidden: int
    latent: int
    layer_norm: bool = True

    @nn.compact
    def __call__(self, za: jnp.ndarray) -> jnp.ndarray:
        x = dense(self.latent, 1.0)(nn.leaky_relu(dense(self.hidden)(za)))
        if self.layer_norm:
            x = nn.LayerNorm(epsilon=LAYER_NORM_EPS)(x)
        return jnp.tanh(x)


class Projection(nn.Module):
    """Dense(hidden) - LeakyReLU - Dense(latent) - tanh: AmelPredDet's projection to
    z_hat' and SPR's projection head. (..., latent) -> (..., latent)."""

    hidden: int
    latent: int

    @nn.compact
    def __call__(self, x: jnp.ndarray) -> jnp.ndarray:
        return jnp.tanh(dense(self.latent, 1.0)(nn.leaky_relu(dense(self.hidden)(x))))


def _gaussian_sample(mu: jnp.ndarray, sigma: jnp.ndarray, key: jax.Array) -> jnp.ndarray:
    """Reparameterised sample mu + sigma * eps of the diagonal Normal (distrax)."""
    return distrax.MultivariateNormalDiag(mu, sigma).sample(seed=key)


# -------------------------------------------------------------------------- interface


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
        if not 0 < c.tau <= 1:
            raise ConfigError(f"repr tau must be in (0, 1], got {c.tau}")
        if not c.temperature > 0 or not c.min_std > 0:
            raise ConfigError(
                f"temperature and min_std must be > 0, got {c.temperature}, {c.min_std}"
            )

    @property
    def latent_dim(self) -> int:
        """Size of z (the critic's and actor's feature size)."""
        return self.obs_dim

    # ---- what subclasses declare

    def _modules(self) -> dict[str, tuple[nn.Module, int]]:
        """Online modules by name, each with its input size."""
        return {}

    def _embed(self, params: dict, obs: jnp.ndarray, key: jax.Array | None) -> jnp.ndarray:
        """Encoder features of obs (..., n) -> (..., latent) from a params dict
        (online or target) holding ``encoder``; key None = deterministic."""
        return obs

    def _forward(self, online, target, obs, action, next_obs, key):
        """(z, loss, extra metrics) from validated (B, n) obs and (B, |A|) float actions."""
        return obs, jnp.zeros((), obs.dtype), {}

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

    def encode(self, online: dict, obs: jnp.ndarray, key: jax.Array | None = None) -> jnp.ndarray:
        """Acting features from the online encoder: obs (..., n) -> z (..., latent).
        key None -> deterministic (Sto: tanh(mu)); a key -> Sto samples tanh(mu + sigma eps)."""
        return self._embed(online, self._check_obs(obs, "obs"), key)

    def forward(
        self,
        online: dict,
        target: dict,
        obs: jnp.ndarray,
        action: jnp.ndarray,
        next_obs: jnp.ndarray,
        key: jax.Array | None,
    ) -> tuple[jnp.ndarray, jnp.ndarray, dict]:
        """One pass for the agent's joint loss over a batch.

        obs, next_obs: (B, n); action: (B, |A|) float, or (B,) int when discrete.
        Returns z (B, latent) for the critic, differentiable w.r.t. ``online``; the
        representation loss (scalar, not multiplied by ``config.coef``; no gradient into
        ``target``); scalar metrics ``repr_loss``, ``repr_z_std`` (mean over latent dims
        of z's batch std, a collapse check) and kind-specific ones.
        """
        obs = self._check_obs(obs, "obs")
        next_obs = self._check_obs(next_obs, "next_obs")
        if obs.ndim != 2 or next_obs.shape != obs.shape:
            raise ValueError(
                f"forward needs obs and next_obs of one shape (B, {self.obs_dim}), "
                f"got {obs.shape} and {next_obs.shape}"
            )
        a = self._action_input(action, obs.shape[0], obs.dtype)
        z, loss, extra = self._forward(online, target, obs, a, next_obs, key)
        metrics = {"repr_loss": loss, "repr_z_std": jnp.mean(jnp.std(z, axis=0)), **extra}
        return z, loss, metrics

    def target_features(self, online: dict, target: dict, obs: jnp.ndarray) -> jnp.ndarray:
        """TD-target features: the target encoder's deterministic z, no gradient."""
        return jax.lax.stop_gradient(self._embed(target, self._check_obs(obs, "obs"), None))

    def actor_features(self, online: dict, target: dict, obs: jnp.ndarray) -> jnp.ndarray:
        """The actor's input, no gradient: the target encoder's deterministic z."""
        return self.target_features(online, target, obs)

    def update_target(self, online: dict, target: dict, tau) -> dict:
        """Polyak, SB3 convention: target <- (1 - tau) target + tau online; ``tau`` is
        the run's ``repr_tau`` (``AgentState.hparams``, traced in a sweep)."""
        return jax.tree.map(
            lambda t, o: (1.0 - tau) * t + tau * o, target, {k: online[k] for k in target}
        )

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
class _Latent(Representation):
    """A learned representation: z has ``config.latent_dim`` features."""

    @property
    def latent_dim(self) -> int:
        return self.config.latent_dim

    def _embed(self, params, obs, key):
        return self._apply("encoder", params, obs)


@dataclasses.dataclass(frozen=True)
class AmelPredDet(_Latent):
    """AmelPredDet: deterministic encoder, transition, projection; InfoNCE between the
    projected z_hat' (keys) and the target encoder's z' (queries)."""

    _target_names: ClassVar[tuple[str, ...]] = ("encoder",)

    def _modules(self):
        c = self.config
        return {
            "encoder": (DetEncoder(c.hidden_dim, c.latent_dim), self.obs_dim),
            "transition": (
                Transition(c.hidden_dim, c.latent_dim),
                c.latent_dim + self.action_dim,
            ),
            "projection": (Projection(c.hidden_dim, c.latent_dim), c.latent_dim),
        }

    def _forward(self, online, target, obs, action, next_obs, key):
        z = self._embed(online, obs, None)
        h = self._apply("transition", online, jnp.concatenate([z, action], -1))
        z_hat = self._apply("projection", online, h)
        z_next = jax.lax.stop_gradient(self._embed(target, next_obs, None))
        loss, accuracy = info_nce(z_next, z_hat, self.config.temperature)
        return z, loss, {"repr_accuracy": accuracy}


@dataclasses.dataclass(frozen=True)
class AmelPredSto(_Latent):
    """AmelPredSto: Gaussian encoder; the reparameterised pre-tanh sample feeds the
    transition, whose Gaussian projection is matched to the target encoder's
    distribution of o' by KL(target || projection)."""

    _target_names: ClassVar[tuple[str, ...]] = ("encoder",)

    def _modules(self):
        c = self.config
        return {
            "encoder": (StoEncoder(c.hidden_dim, c.latent_dim, c.min_std), self.obs_dim),
            "transition": (
                Transition(c.hidden_dim, c.latent_dim),
                c.latent_dim + self.action_dim,
            ),
            "projection": (GaussianHead(c.latent_dim, c.min_std), c.latent_dim),
        }

    def _distribution(self, params, obs):
        return self._apply("encoder", params, obs)

    def _embed(self, params, obs, key):
        mu, sigma = self._distribution(params, obs)
        return jnp.tanh(mu if key is None else _gaussian_sample(mu, sigma, key))

    def _forward(self, online, target, obs, action, next_obs, key):
        if key is None:
            raise ValueError("amelpred-sto's forward samples the encoder: pass a PRNG key")
        mu, sigma = self._distribution(online, obs)
        u = _gaussian_sample(mu, sigma, key)
        h = self._apply("transition", online, jnp.concatenate([u, action], -1))
        mu_hat, sigma_hat = self._apply("projection", online, h)
        mu_next, sigma_next = jax.lax.stop_gradient(self._distribution(target, next_obs))
        loss = jnp.mean(diagonal_gaussian_kl(mu_next, sigma_next, mu_hat, sigma_hat))
        return jnp.tanh(u), loss, {"repr_sigma": jnp.mean(sigma)}


@dataclasses.dataclass(frozen=True)
class SPR(_Latent):
    """Vector SPR: Det encoder, projection head shared by both branches, transition
    without LayerNorm, online-only prediction; one-step normalised L2 against the
    target encoder + target projection of o'."""

    _target_names: ClassVar[tuple[str, ...]] = ("encoder", "projection")

    def _modules(self):
        c = self.config
        return {
            "encoder": (DetEncoder(c.hidden_dim, c.latent_dim), self.obs_dim),
            "transition": (
                Transition(c.hidden_dim, c.latent_dim, layer_norm=False),
                c.latent_dim + self.action_dim,
            ),
            "projection": (Projection(c.hidden_dim, c.latent_dim), c.latent_dim),
            "prediction": (dense(c.latent_dim, 1.0), c.latent_dim),
        }

    def _forward(self, online, target, obs, action, next_obs, key):
        z = self._embed(online, obs, None)
        h = self._apply("transition", online, jnp.concatenate([z, action], -1))
        y_hat = self._apply("prediction", online, self._apply("projection", online, h))
        y = self._apply("projection", target, self._embed(target, next_obs, None))
        loss = normalised_l2(jax.lax.stop_gradient(y), y_hat)
        return z, loss, {}


@dataclasses.dataclass(frozen=True)
class Ni(_Latent):
    """TD3-Ni (Ni et al. 2024, ZP with the online encoder as target): ELU encoder and
    latent model (named ``transition``); loss sum_d (model(z, a) - sg(f(o')))^2, mean
    over the batch, as their code's 'l2' objective. The Polyak target encoder only
    serves TD targets; the actor sees the online z, detached."""

    _target_names: ClassVar[tuple[str, ...]] = ("encoder",)

    def _modules(self):
        c = self.config
        h, mh = c.hidden_dim, c.model_hidden_dim
        return {
            "encoder": (MLP((h, h), c.latent_dim, nn.elu), self.obs_dim),
            "transition": (MLP((mh, mh), c.latent_dim, nn.elu), c.latent_dim + self.action_dim),
        }

    def _forward(self, online, target, obs, action, next_obs, key):
        z = self._embed(online, obs, None)
        z_next_hat = self._apply("transition", online, jnp.concatenate([z, action], -1))
        z_next = jax.lax.stop_gradient(self._embed(online, next_obs, None))
        return z, squared_l2(z_next_hat, z_next), {}

    def actor_features(self, online, target, obs):
        """The actor's input: the online encoder's z, no gradient."""
        return jax.lax.stop_gradient(self._embed(online, self._check_obs(obs, "obs"), None))


_KINDS = {
    "none": Representation,
    "amelpred-det": AmelPredDet,
    "amelpred-sto": AmelPredSto,
    "spr": SPR,
    "ni": Ni,
}


def make_representation(
    config: ReprConfig, obs_dim: int, action_dim: int, discrete: bool
) -> Representation:
    """The representation of ``config.kind``; ``ConfigError`` on a bad combination."""
    if config.kind not in _KINDS:
        raise ConfigError(
            f"unknown representation {config.kind!r}; choose one of {', '.join(REPRS)}"
        )
    if discrete and config.kind in CONTINUOUS_ONLY_REPRS:
        raise ConfigError(f"representation {config.kind!r} needs continuous actions")
    return _KINDS[config.kind](config, obs_dim, action_dim, bool(discrete))
