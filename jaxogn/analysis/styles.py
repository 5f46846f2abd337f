"""How methods look and group in the report: fixed colours and markers, the figure
families, the default probability-of-improvement pairs and the paper's order.

Method names are parsed with ``jaxogn.methods.Method``; a name outside the paper's
scheme (a sweep label, say) still gets a style, sorts last and lands in 'Other'.
"""

from __future__ import annotations

from collections.abc import Sequence

from jaxogn.analysis.figures import Style
from jaxogn.methods import Method, algorithms

#: Fixed colours of the paper's methods, so a method looks the same in every report;
#: TC runs take a darker shade of their TS algorithm's hue, dashed, with an x marker.
PAPER_COLOURS = {
    "DQN": "tab:blue",
    "TD3": "tab:red",
    "SAC": "tab:green",
    "DQN/TC": "#0b2e59",
    "TD3/TC": "#6b0f0f",
    "SAC/TC": "#0d4d0d",
    "DQN-AmelPredDet": "tab:cyan",
    "TD3-AmelPredDet": "tab:pink",
    "SAC-AmelPredDet": "tab:olive",
    "DQN-AmelPredSto": "tab:purple",
    "TD3-AmelPredSto": "tab:orange",
    "SAC-AmelPredSto": "tab:brown",
    "TD3-SPR": "tab:gray",
    "SAC-SPR": "black",
    "TD3-Ni": "#d4a017",
}
OTHER_COLOURS = ("#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02", "#a6761d")
#: Marker per representation.
MARKERS = {"none": "o", "amelpred-det": "s", "amelpred-sto": "^", "spr": "D", "ni": "v"}


def _parsed(methods: Sequence[str]) -> dict[str, Method | None]:
    """Display names -> ``Method``; only exact display names count (not slugs)."""
    out = {}
    for m in methods:
        method = Method.try_parse(m)
        out[m] = method if method is not None and method.name == m else None
    return out


def families(methods: Sequence[str]) -> dict[str, list[str]]:
    """Method groups of the figures, each only where its methods are present.

    Vanilla, AmelPredDet and AmelPredSto (TS observations, one per algorithm); the
    SOTA comparison (TD3/SAC vanilla, -AmelPredSto, -SPR, TD3-Ni) when an SPR or Ni run
    exists; TS vs TC when a TC run exists; 'Other' for methods in none of these.
    """
    parsed = {m: p for m, p in _parsed(methods).items() if p is not None}
    ts = {m: p for m, p in parsed.items() if p.obs == "ts"}
    groups = {
        "Vanilla": [m for m, p in ts.items() if p.repr == "none"],
        "AmelPredDet": [m for m, p in ts.items() if p.repr == "amelpred-det"],
        "AmelPredSto": [m for m, p in ts.items() if p.repr == "amelpred-sto"],
    }
    if any(p.repr in ("spr", "ni") for p in ts.values()):
        groups["SOTA comparison"] = [
            m
            for m, p in ts.items()
            if p.algo in ("td3", "sac") and p.repr in ("none", "amelpred-sto", "spr", "ni")
        ]
    if any(p.obs == "tc" for p in parsed.values()):
        groups["TS vs TC"] = [m for m, p in parsed.items() if p.repr == "none"]
    grouped = {m for members in groups.values() for m in members}
    groups["Other"] = [m for m in methods if m not in grouped]
    return {name: members for name, members in groups.items() if members}


def default_pairs(methods: Sequence[str]) -> list[tuple[str, str]]:
    """TS vs TC, AmelPredSto vs vanilla and AmelPredDet vs vanilla per algorithm (the
    paper's comparisons), where both runs exist."""
    present = set(methods)
    candidates = [(Method(a).name, Method(a, obs="tc").name) for a in algorithms()] + [
        (Method(a, rep).name, Method(a).name)
        for rep in ("amelpred-sto", "amelpred-det")
        for a in algorithms()
    ]
    return [(x, y) for x, y in candidates if x in present and y in present]


def sort_methods(items: dict) -> dict:
    """``items`` keyed by method, in the paper's order (algorithm, TS before TC, then
    representation), unknown names last in alphabetical order."""
    parsed = _parsed(list(items))

    def key(m):
        p = parsed[m]
        if p is None:
            return (1, 0, 0, 0, m)
        algo, rep, obs = p.sort_key()
        return (0, algo, obs, rep, m)

    return {m: items[m] for m in sorted(items, key=key)}


def method_styles(methods: Sequence[str]) -> dict[str, Style]:
    """A fixed style per paper method (colour, marker by representation, TC dashed);
    other names get the next free colour."""
    styles, extra = {}, iter(OTHER_COLOURS * (1 + len(methods) // len(OTHER_COLOURS)))
    for m, p in _parsed(methods).items():
        colour = PAPER_COLOURS.get(m) or next(extra)
        tc = p is not None and p.obs == "tc"
        marker = "o" if p is None else "x" if tc else MARKERS[p.repr]
        styles[m] = Style(colour, "--" if tc else "-", marker)
    return styles
