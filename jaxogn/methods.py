"""What a method is called: ``Method(algo, repr, obs)`` with its display name, its slug
(run directory names, CLI selections) and its parse; the paper's grid and tables.

    Method("td3", "amelpred-sto").name      # 'TD3-AmelPredSto'
    Method("sac", "none", "tc").slug        # 'sac-tc'
    Method.parse("SAC/TC") == Method.parse("sac-tc") == Method("sac", "none", "tc")

Imports nothing of jaxogn: the config, the grid, the report and the CLI all name
methods through this module.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

#: Algorithms and their display names.
ALGO_NAMES = {"dqn": "DQN", "td3": "TD3", "sac": "SAC"}
#: Representations and their display suffixes ('' for none).
REPR_NAMES = {
    "none": "",
    "amelpred-det": "AmelPredDet",
    "amelpred-sto": "AmelPredSto",
    "spr": "SPR",
    "ni": "Ni",
}
ALGOS = tuple(ALGO_NAMES)
REPRS = tuple(REPR_NAMES)
#: Observations a run trains on: target sensors O_TS (the paper's default) and target
#: coordinates O_TC (the env also offers 'base', O_base, for research use).
OBSERVATIONS = ("ts", "tc")
#: Representations that need continuous actions (an actor) and cannot go with DQN.
CONTINUOUS_ONLY_REPRS = ("spr", "ni")

_NAME_RE = re.compile(
    r"^(dqn|td3|sac)(?:-(amelpreddet|amelpredsto|spr|ni))?(?:[/-](tc|ts))?$", re.IGNORECASE
)
_REPR_BY_SUFFIX = {v.lower(): k for k, v in REPR_NAMES.items() if v}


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
            ("algorithm", self.algo, ALGOS),
            ("representation", self.repr, REPRS),
            ("observation", self.obs, OBSERVATIONS),
        ):
            if value not in choices:
                raise ValueError(f"unknown {what} {value!r}; choose one of {', '.join(choices)}")

    @property
    def name(self) -> str:
        """Display name: 'TD3', 'TD3-AmelPredSto', 'SAC/TC'."""
        name = ALGO_NAMES[self.algo]
        if self.repr != "none":
            name += "-" + REPR_NAMES[self.repr]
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
        return ALGOS.index(self.algo), REPRS.index(self.repr), OBSERVATIONS.index(self.obs)

    @classmethod
    def parse(cls, text: str) -> Method:
        """A name or a slug, case-insensitive ('TD3-AmelPredSto', 'sac-tc'); a
        ``ValueError`` naming the accepted forms otherwise."""
        m = _NAME_RE.match(text.strip())
        if not m:
            raise ValueError(
                f"unknown method {text!r}; expected ALGO[-REPR][/TC] such as "
                "'TD3-AmelPredSto', 'SAC/TC' or their slugs 'td3-amelpredsto', 'sac-tc'"
            )
        algo, suffix, obs = m.groups()
        rep = _REPR_BY_SUFFIX[suffix.lower()] if suffix else "none"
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
