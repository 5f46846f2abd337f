"""What a method is called: ``Method(algo, repr, obs)`` with its display name, its slug
(run directory names, CLI selections) and its parse; the paper's grid and tables.

    Method("td3", "amelpred-sto").name      # 'TD3-AmelPredSto'
    Method("sac", "none", "tc").slug        # 'sac-tc'
    Method.parse("SAC/TC") == Method.parse("sac-tc") == Method("sac", "none", "tc")

Imports only ``jaxogn.kinds`` (the registered algorithms and representations, whose
names it reads): the config, the grid, the report and the CLI all name methods through
this module.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from jaxogn.kinds import ALGORITHMS, REPRESENTATIONS

#: Observations a run trains on: target sensors O_TS (the paper's default) and target
#: coordinates O_TC (the env also offers 'base', O_base, for research use).
OBSERVATIONS = ("ts", "tc")


def algorithms() -> tuple[str, ...]:
    """The registered algorithms (``jaxogn.kinds``), in table order."""
    return tuple(ALGORITHMS)


def representations() -> tuple[str, ...]:
    """The registered representation kinds (``jaxogn.kinds``), in table order."""
    return tuple(REPRESENTATIONS)


def continuous_only() -> tuple[str, ...]:
    """Representations that need continuous actions (an actor) and cannot go with DQN."""
    return tuple(k for k, s in REPRESENTATIONS.items() if s.continuous_only)


#: The module's tables, read from the registry when asked for (``ALGOS``, ``REPRS``,
#: ``ALGO_NAMES``: name -> display name, ``REPR_NAMES``: kind -> display suffix,
#: ``CONTINUOUS_ONLY_REPRS``), so that a kind registered later is in them.
_TABLES = {
    "ALGOS": algorithms,
    "REPRS": representations,
    "CONTINUOUS_ONLY_REPRS": continuous_only,
    "ALGO_NAMES": lambda: {n: s.display for n, s in ALGORITHMS.items()},
    "REPR_NAMES": lambda: {k: s.display for k, s in REPRESENTATIONS.items()},
}


def __getattr__(name: str):
    if name in _TABLES:
        return _TABLES[name]()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _name_pattern() -> re.Pattern:
    """ALGO[-REPR][/TC or -TC] over the registered names, case-insensitive."""
    algos = "|".join(map(re.escape, ALGORITHMS))
    suffixes = "|".join(re.escape(s.display) for s in REPRESENTATIONS.values() if s.display)
    return re.compile(rf"^({algos})(?:-({suffixes}))?(?:[/-](tc|ts))?$", re.IGNORECASE)


@dataclass(frozen=True)
class Method:
    """An algorithm, a representation and the observation it trains on.

    Attributes:
        algo: 'dqn', 'td3' or 'sac'.  repr: a ``REPRS`` kind.  obs: 'ts' or 'tc'.
    """

    algo: str
    repr: str = "none"
    obs: str = "ts"

    def __post_init__(self):
        for what, value, choices in (
            ("algorithm", self.algo, algorithms()),
            ("representation", self.repr, representations()),
            ("observation", self.obs, OBSERVATIONS),
        ):
            if value not in choices:
                raise ValueError(f"unknown {what} {value!r}; choose one of {', '.join(choices)}")

    @property
    def name(self) -> str:
        """Display name: 'TD3', 'TD3-AmelPredSto', 'SAC/TC'."""
        name = ALGORITHMS[self.algo].display
        if self.repr != "none":
            name += "-" + REPRESENTATIONS[self.repr].display
        return name + ("/TC" if self.obs == "tc" else "")

    @property
    def slug(self) -> str:
        """File-system and CLI form: 'td3-amelpredsto', 'sac-tc'."""
        return self.name.lower().replace("/", "-")

    @property
    def family(self) -> str:
        """The method without its observation: 'TD3' for both 'TD3' and 'TD3/TC'."""
        return Method(self.algo, self.repr).name

    @property
    def discrete(self) -> bool:
        """Whether the method acts in the discrete action space (DQN)."""
        return self.algo == "dqn"

    def sort_key(self) -> tuple[int, int, int]:
        """Order of the paper's tables: algorithm, then representation, TS before TC."""
        return (
            algorithms().index(self.algo),
            representations().index(self.repr),
            OBSERVATIONS.index(self.obs),
        )

    @classmethod
    def parse(cls, text: str) -> Method:
        """A name or a slug, case-insensitive ('TD3-AmelPredSto', 'sac-tc'); a
        ``ValueError`` naming the accepted forms otherwise."""
        m = _name_pattern().match(text.strip())
        if not m:
            raise ValueError(
                f"unknown method {text!r}; expected ALGO[-REPR][/TC] such as "
                "'TD3-AmelPredSto', 'SAC/TC' or their slugs 'td3-amelpredsto', 'sac-tc'"
            )
        algo, suffix, obs = m.groups()
        by_suffix = {s.display.lower(): k for k, s in REPRESENTATIONS.items() if s.display}
        rep = by_suffix[suffix.lower()] if suffix else "none"
        return cls(algo.lower(), rep, (obs or "ts").lower())

    @classmethod
    def try_parse(cls, text: str) -> Method | None:
        """``parse``, or None for a name that is not a method (e.g. a sweep label)."""
        try:
            return cls.parse(text)
        except ValueError:
            return None


#: Every configuration of the paper's experiment (15), in the grid's order.
PAPER_GRID = (
    Method("dqn"),
    Method("dqn", "amelpred-det"),
    Method("dqn", "amelpred-sto"),
    Method("td3"),
    Method("td3", "amelpred-det"),
    Method("td3", "amelpred-sto"),
    Method("sac"),
    Method("sac", "amelpred-det"),
    Method("sac", "amelpred-sto"),
    Method("dqn", obs="tc"),
    Method("td3", obs="tc"),
    Method("sac", obs="tc"),
    Method("td3", "spr"),
    Method("sac", "spr"),
    Method("td3", "ni"),
)

#: The methods of the paper's complexity table (O_TS), in its order.
COST_TABLE = (
    Method("dqn"),
    Method("dqn", "amelpred-det"),
    Method("dqn", "amelpred-sto"),
    Method("sac"),
    Method("sac", "spr"),
    Method("sac", "amelpred-det"),
    Method("sac", "amelpred-sto"),
    Method("td3"),
    Method("td3", "spr"),
    Method("td3", "amelpred-det"),
    Method("td3", "amelpred-sto"),
    Method("td3", "ni"),
)


def cost_methods() -> tuple[Method, ...]:
    """``COST_TABLE``, then every registered representation it does not list, with each
    algorithm it can go with (``jaxogn cost``'s rows)."""
    listed = {m.repr for m in COST_TABLE}
    extra = [
        Method(algo, kind)
        for kind, spec in REPRESENTATIONS.items()
        if kind not in listed
        for algo, a in ALGORITHMS.items()
        if not (spec.continuous_only and a.load().discrete)
    ]
    return (*COST_TABLE, *extra)
