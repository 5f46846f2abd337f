"""The package's import graph against the README's layout (section "Layout").

The README claims: each room (a top-level module or sub-package of ``jaxogn``) holds one
layer and imports only the rooms listed before it, with no import cycle, also none
through ``importlib``; ``methods.py`` and ``envs/protocol.py`` import nothing of
jaxogn; ``analysis/`` never imports ``experiment/``. The imports are read with
``ast`` from the source (module-level and function-level ones, and
``importlib.import_module`` of a literal name), so the graph is the code's, not one
import's side effects.
"""

from __future__ import annotations

import ast
import graphlib
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "jaxogn"


def module_files() -> dict[str, Path]:
    """Module name -> source file of every module of the package."""
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


MODULES = module_files()


def _import_module_name(node: ast.Call) -> str | None:
    """The literal module name of an ``importlib.import_module("...")`` call."""
    func = node.func
    name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", None)
    if name == "import_module" and node.args and isinstance(node.args[0], ast.Constant):
        return node.args[0].value
    return None


def _from_base(module: str, path: Path, node: ast.ImportFrom) -> str:
    """The absolute module of a ``from ... import`` (relative ones resolved)."""
    if not node.level:
        return node.module
    package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    base = package[: len(package) - node.level + 1]
    return ".".join(base + ([node.module] if node.module else []))


def imports_of(module: str) -> set[str]:
    """The package's modules that ``module`` imports anywhere in its source."""
    path = MODULES[module]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = _from_base(module, path, node)
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                found.add(sub if sub in MODULES else base)
        elif isinstance(node, ast.Call) and _import_module_name(node):
            found.add(_import_module_name(node))
    return {name for name in found if name in MODULES and name != module}


GRAPH = {module: imports_of(module) for module in MODULES}


def room_of(module: str) -> str:
    """The README room of a module: ``name.py`` or ``name/`` (the package's own
    ``__init__`` is ``__init__.py``)."""
    parts = module.split(".")
    if len(parts) == 1:
        return "__init__.py"
    return f"{parts[1]}/" if (PACKAGE / parts[1]).is_dir() else f"{parts[1]}.py"


def readme_rooms() -> list[list[str]]:
    """The rooms of the README's layout block, in order; a line may name several."""
    text = (ROOT / "README.md").read_text()
    block = text.split("## Layout", 1)[1].split("```", 2)[1]
    rooms = []
    for line in block.splitlines():
        match = re.match(r"^  (\S+(?:, \S+)*)(?:\s{2,}|$)", line)
        if match:
            rooms.append(match.group(1).split(", "))
    return rooms


ROOMS = readme_rooms()
ORDER = {name: i for i, names in enumerate(ROOMS) for name in names}


def test_the_import_graph_has_no_cycle():
    sorter = graphlib.TopologicalSorter(GRAPH)
    try:
        order = list(sorter.static_order())
    except graphlib.CycleError as err:
        raise AssertionError(f"import cycle: {' -> '.join(err.args[1])}") from None
    assert set(order) == set(MODULES)


def test_the_graph_sees_function_level_and_importlib_imports():
    assert "jaxogn.sim.mjx_backend" in GRAPH["jaxogn.env"]  # a function-level import
    assert "jaxogn.sim.physics" in GRAPH["jaxogn.sim.pallas_kernel"]


def test_the_readme_lists_every_room_once():
    listed = [name for names in ROOMS for name in names]
    assert len(listed) == len(set(listed))
    assert set(listed) == {room_of(module) for module in MODULES}


def test_a_room_imports_only_rooms_listed_before_it():
    wrong = sorted(
        f"{module} -> {target}"
        for module, targets in GRAPH.items()
        for target in targets
        if ORDER[room_of(target)] > ORDER[room_of(module)]
    )
    assert not wrong, wrong


def test_the_rooms_that_import_nothing_of_jaxogn():
    for module in ("jaxogn.kinds", "jaxogn.protocol", "jaxogn.envs.protocol"):
        assert not GRAPH[module], module
    assert GRAPH["jaxogn.methods"] == {"jaxogn.kinds"}


def test_analysis_never_imports_experiment():
    wrong = {
        module: targets
        for module, targets in GRAPH.items()
        if room_of(module) == "analysis/" and any(room_of(t) == "experiment/" for t in targets)
    }
    assert not wrong, wrong
