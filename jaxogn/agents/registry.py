"""The representation of a ``ReprConfig``: its kind's class, from the declarations of
``jaxogn.kinds``."""

from __future__ import annotations

from jaxogn.config import ConfigError, ReprConfig, check_repr_config
from jaxogn.kinds import REPRESENTATIONS
from jaxogn.representations.base import Representation


def make_representation(
    config: ReprConfig, obs_dim: int, action_dim: int, discrete: bool
) -> Representation:
    """The representation of ``config.kind``; ``ConfigError`` on a bad combination or
    invalid settings (``check_repr_config``, for configs built by hand)."""
    spec = REPRESENTATIONS.get(config.kind)
    if spec is None:
        raise ConfigError(
            f"unknown representation {config.kind!r}; choose one of {', '.join(REPRESENTATIONS)}"
        )
    if discrete and spec.continuous_only:
        raise ConfigError(f"representation {config.kind!r} needs continuous actions")
    check_repr_config(config)
    return spec.load()(config, obs_dim, action_dim, bool(discrete))
