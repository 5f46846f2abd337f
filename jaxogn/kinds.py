"""What representations and algorithms there are: each declares itself here once.

A ``ReprSpec`` names a representation kind (``kind``, its display suffix), its config
defaults (``ReprConfig`` overrides), the ``ReprConfig`` fields it makes sweepable (each
becomes the hyperparameter ``repr_<field>``), whether it needs continuous actions, and
its class; the class itself says how its encoder exports (``export_encoder``) and which
of its modules act at evaluation (``eval_modules``, the cost table's count). An
``AlgoSpec`` does the same for an algorithm, whose class builds itself from a config
(``make``) and declares its export head (``export_head``) and evaluated parameter groups
(``eval_groups``). The method name parser
(``jaxogn.methods``), the config defaults and ``HPARAMS`` (``jaxogn.config``), the
representation factory (``jaxogn.agents.registry``), export and
``jaxogn cost`` all read these tables.

    register_representation(ReprSpec("toy", "Toy", ToyRepresentation, hparams=("temperature",)))
    unregister_representation("toy")

Imports nothing of jaxogn: a class is given as ``'module:Name'`` and imported on first
use, so that naming methods stays light and free of import cycles.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field


@dataclass(frozen=True)
class ReprSpec:
    """A representation's declaration.

    Attributes:
        kind: config and CLI name ('amelpred-det').
        display: suffix of method names ('AmelPredDet'; '' for 'none').
        cls: the ``Representation`` subclass, or 'module:Name' to import it lazily.
        defaults: ``ReprConfig`` field overrides of this kind's defaults.
        hparams: ``ReprConfig`` fields this kind reads per run (traced in a sweep),
            swept as ``repr_<field>``.
        continuous_only: needs continuous actions (an actor), so no DQN.
    """

    kind: str
    display: str
    cls: str | type
    defaults: dict = field(default_factory=dict)
    hparams: tuple[str, ...] = ()
    continuous_only: bool = False

    def load(self) -> type:
        """The class (imported on first use when given as 'module:Name')."""
        return _load(self.cls)


@dataclass(frozen=True)
class AlgoSpec:
    """An algorithm's declaration.

    Attributes:
        name: config and CLI name ('td3').  display: method name prefix ('TD3').
        cls: the algorithm class, or 'module:Name'.
        defaults: ``AgentConfig`` field overrides (SB3's defaults of the algorithm).
        with_repr: further overrides when a representation feeds it features.
    """

    name: str
    display: str
    cls: str | type
    defaults: dict = field(default_factory=dict)
    with_repr: dict = field(default_factory=dict)

    def load(self) -> type:
        """The class (imported on first use when given as 'module:Name')."""
        return _load(self.cls)


def _load(cls: str | type) -> type:
    if not isinstance(cls, str):
        return cls
    module, _, name = cls.partition(":")
    return getattr(importlib.import_module(module), name)


#: Registered representations by kind, in table order.
REPRESENTATIONS: dict[str, ReprSpec] = {}
#: Registered algorithms by name, in table order.
ALGORITHMS: dict[str, AlgoSpec] = {}


def register_representation(spec: ReprSpec) -> ReprSpec:
    """Add a representation kind (``ValueError`` if the kind or its display name is
    taken); ``unregister_representation`` undoes it."""
    taken = {s.display.lower() for s in REPRESENTATIONS.values()}
    if spec.kind in REPRESENTATIONS or spec.display.lower() in taken:
        raise ValueError(f"representation {spec.kind!r} ({spec.display!r}) is registered")
    REPRESENTATIONS[spec.kind] = spec
    return spec


def unregister_representation(kind: str) -> None:
    """Remove a kind that ``register_representation`` added."""
    del REPRESENTATIONS[kind]


def register_algorithm(spec: AlgoSpec) -> AlgoSpec:
    """Add an algorithm (``ValueError`` if its name is taken)."""
    if spec.name in ALGORITHMS:
        raise ValueError(f"algorithm {spec.name!r} is registered")
    ALGORITHMS[spec.name] = spec
    return spec


#: TD3-Ni's settings (Ni et al. 2024), where they differ from the AmelPred family's.
_NI_DEFAULTS = dict(latent_dim=50, hidden_dim=512, lr=1e-4, tau=0.005, coef=10.0)

for _repr in (
    ReprSpec("none", "", "jaxogn.representations.base:Representation"),
    ReprSpec("amelpred-det", "AmelPredDet", "jaxogn.amelpred:AmelPredDet"),
    ReprSpec(
        "amelpred-sto",
        "AmelPredSto",
        "jaxogn.amelpred:AmelPredSto",
        hparams=("min_std", "target_sample", "separate_samples"),
    ),
    ReprSpec("spr", "SPR", "jaxogn.representations.spr:SPR", continuous_only=True),
    ReprSpec("ni", "Ni", "jaxogn.representations.ni:Ni", _NI_DEFAULTS, continuous_only=True),
):
    register_representation(_repr)

for _algo in (
    AlgoSpec(
        "dqn",
        "DQN",
        "jaxogn.agents.dqn:DQN",
        dict(
            hidden=(64, 64),
            lr=1e-4,
            batch_size=32,
            tau=1.0,
            train_freq=4,
            target_update_interval=10_000,
            max_grad_norm=10.0,
        ),
    ),
    AlgoSpec("td3", "TD3", "jaxogn.agents.td3:TD3", with_repr=dict(hidden=(256, 256))),
    AlgoSpec("sac", "SAC", "jaxogn.agents.sac:SAC", dict(hidden=(256, 256), lr=3e-4)),
):
    register_algorithm(_algo)
