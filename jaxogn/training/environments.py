"""The env of a run: ``TrainConfig.env`` -> a protocol ``Env``
(``jaxogn.envs.protocol``), its params and its evaluation hook.

- 'ogn': the paper's task (``OGNEnv`` on ``env_params(config)``), evaluated with the
  24 targets x trials protocol (``NavigationEvaluation``: SR, SPL, DTS).
- 'gymnax:<id>' (``jaxogn.envs.gymnax_env``) and 'brax:<name>[@<backend>]'
  (``jaxogn.envs.brax_env``), evaluated by episodic return (``ReturnEvaluation``,
  ``eval_trials`` episodes per seed). Their packages are optional extras, imported
  only here, when such an env is asked for.
- 'custom:<name>': any protocol env object with its params, passed in (``make_train(
  config, env=(env, params))``), evaluated by episodic return like gymnax and Brax.
"""

from __future__ import annotations

from typing import Any

import jax

from jaxogn.config import ConfigError, TrainConfig, env_family
from jaxogn.env import EnvParams
from jaxogn.envs.ogn import OGNEnv
from jaxogn.envs.protocol import Env, MissingPackage
from jaxogn.training.evaluate import NavigationEvaluation, ReturnEvaluation


def env_params(config: TrainConfig) -> EnvParams:
    """The OGN env of a run: observation, backend, action type and task (variants too)."""
    task = config.task_params
    return EnvParams(
        task=task,
        observation=config.observation,
        backend=config.backend,
        action_type="discrete" if config.method_id.discrete else "continuous",
        rollout="pallas" if _pallas_rollout(config) else "jax",
    )


def _pallas_rollout(config: TrainConfig) -> bool:
    """The agent step's physics as one Pallas kernel: on accelerators with the analytic
    backend (measured 13x faster per agent step on an H200; see BENCHMARKS.md), every
    task variant included."""
    return jax.default_backend() != "cpu" and config.backend == "analytic"


def evaluation_class(config: TrainConfig) -> type:
    """The ``Evaluation`` class of ``config.env`` (its ``headline``), without building
    the env."""
    return NavigationEvaluation if env_family(config.env)[0] == "ogn" else ReturnEvaluation


def make_env(config: TrainConfig, custom: tuple[Env, Any] | None = None):
    """(env, params, evaluation) of ``config.env`` (``custom``: the (env, params) of a
    'custom:<name>' env); ``ConfigError`` (one line) for an unknown env, a missing
    optional package, or an algorithm that does not fit the env's actions (DQN needs
    discrete ones, TD3 and SAC continuous ones)."""
    family, name = env_family(config.env)
    if (family == "custom") != (custom is not None):
        raise ConfigError(
            "an env object goes with a 'custom:<name>' env (make_train(config, env=(env, "
            f"params))), and a custom env needs one; got env {config.env!r}"
        )
    if family == "ogn":
        params = env_params(config)
        return OGNEnv.for_params(params), params, NavigationEvaluation(config.eval_max_steps)
    env, params = custom if family == "custom" else _make_optional(family, name)
    if env.action.discrete != config.method_id.discrete:
        fits = "dqn" if env.action.discrete else "td3 or sac"
        raise ConfigError(f"{config.env} has {env.action.kind} actions; use {fits}")
    return env, params, ReturnEvaluation(env, env.max_episode_steps)


def _make_optional(family: str, name: str) -> tuple[Env, Any]:
    """A gymnax or Brax env (its package imported here); ``ConfigError`` without it or
    for an unknown name."""
    try:
        if family == "gymnax":
            from jaxogn.envs.gymnax_env import make_gymnax

            return make_gymnax(name)
        from jaxogn.envs.brax_env import DEFAULT_BACKEND, make_brax

        name, _, backend = name.partition("@")
        return make_brax(name, backend or DEFAULT_BACKEND)
    except (MissingPackage, ValueError) as e:
        raise ConfigError(str(e)) from None
