"""The representation of a ``ReprConfig``: the one place kinds map to classes."""

from __future__ import annotations

from jaxogn.amelpred import AmelPredDet, AmelPredSto
from jaxogn.config import ConfigError, ReprConfig
from jaxogn.methods import CONTINUOUS_ONLY_REPRS, REPRS
from jaxogn.representations.base import Representation
from jaxogn.representations.ni import Ni
from jaxogn.representations.spr import SPR

KINDS = {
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
    if config.kind not in KINDS:
        raise ConfigError(
            f"unknown representation {config.kind!r}; choose one of {', '.join(REPRS)}"
        )
    if discrete and config.kind in CONTINUOUS_ONLY_REPRS:
        raise ConfigError(f"representation {config.kind!r} needs continuous actions")
    return KINDS[config.kind](config, obs_dim, action_dim, bool(discrete))
