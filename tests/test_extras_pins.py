"""Installing an extra must not downgrade a base dependency: wherever a package of an
extra caps a base dependency from above (gymnax 1.1: gymnasium < 1.4), the base pin
caps it at least as tightly, so that ``pip install jaxogn`` never picks a version the
extra then replaces, unless ``LEFT_TO_THE_EXTRA`` says why not. Checked from
pyproject.toml and the installed packages' metadata (no network; extras not installed
here are skipped)."""

from __future__ import annotations

import importlib.metadata as metadata
import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.version import Version

ROOT = Path(__file__).resolve().parent.parent
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
BASE = {Requirement(r).name.lower(): Requirement(r) for r in PROJECT["dependencies"]}
#: Caps left to the extra, on purpose: (package, dependency) -> why (README says so).
LEFT_TO_THE_EXTRA = {
    ("gymnax", "jax"): "gymnax 1.1 caps jax < 0.12; capping jax for one optional env "
    "family would hold every user back, so with [gymnax] pip resolves jax 0.11",
}
EXTRAS = {
    (extra, Requirement(r).name)
    for extra, reqs in PROJECT["optional-dependencies"].items()
    for r in reqs
}


def _upper(requirement: Requirement) -> Version | None:
    """The tightest upper bound of a requirement's specifier (``<`` or ``<=``), or None."""
    caps = [Version(s.version) for s in requirement.specifier if s.operator in ("<", "<=")]
    return min(caps, default=None)


@pytest.mark.parametrize(("extra", "package"), sorted(EXTRAS))
def test_extra_does_not_downgrade_a_base_dependency(extra, package):
    try:
        requires = metadata.requires(package) or []
    except metadata.PackageNotFoundError:
        pytest.skip(f"{package} (extra {extra}) is not installed")
    for text in requires:
        req = Requirement(text)
        if req.marker is not None and not req.marker.evaluate({"extra": ""}):
            continue  # an extra of the package itself
        base = BASE.get(req.name.lower())
        cap = _upper(req)
        if base is None or cap is None or (package, req.name) in LEFT_TO_THE_EXTRA:
            continue
        ours = _upper(base)
        assert ours is not None and ours <= cap, (
            f"{package} (extra {extra}) needs {req}; the base pin {base} allows newer "
            f"{req.name}, which installing the extra would downgrade"
        )
