"""The files a reusable package carries: licence, citation, changelog, typing marker,
and one version number that every place reporting it agrees with."""

import importlib.metadata
import re
import tomllib
from pathlib import Path

import yaml

import jaxogn

ROOT = Path(__file__).resolve().parents[1]


def test_version_has_one_source():
    """pyproject reads the version from ``jaxogn.version`` (which ``jaxogn.__version__``
    re-exports) instead of repeating it."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" not in project["project"]
    assert "version" in project["project"]["dynamic"]
    assert project["tool"]["setuptools"]["dynamic"]["version"] == {
        "attr": "jaxogn.version.__version__"
    }
    assert re.fullmatch(r"\d+\.\d+\.\d+", jaxogn.__version__)


def test_installed_metadata_and_citation_agree_with_the_version():
    assert importlib.metadata.version("jaxogn") == jaxogn.__version__
    citation = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert str(citation["version"]) == jaxogn.__version__
    headings = re.findall(r"^## (\d+\.\d+\.\d+)", (ROOT / "CHANGELOG.md").read_text(), re.M)
    assert headings[0] == jaxogn.__version__


def test_citation_names_the_software_and_the_paper():
    citation = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert citation["cff-version"] == "1.2.0"
    assert citation["type"] == "software" and citation["license"] == "MIT"
    paper = citation["preferred-citation"]
    assert (
        paper["title"] == "Self-Predictive Representation for Autonomous UAV Object-Goal Navigation"
    )
    families = [a["family-names"] for a in paper["authors"]]
    assert families == ["Ayala", "Sui", "Cruz", "Torok", "Deghat", "Fernandes"]


def test_licence_matches_pyproject_and_typing_marker_ships():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert project["project"]["license"] == {"text": "MIT"}
    licence = (ROOT / "LICENSE").read_text()
    assert licence.startswith("MIT License") and "the jaxogn authors" in licence
    assert (ROOT / "jaxogn" / "py.typed").exists()
    assert "py.typed" in project["tool"]["setuptools"]["package-data"]["jaxogn"]
