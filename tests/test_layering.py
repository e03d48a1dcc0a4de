"""The pipeline's layering: a stage imports only earlier stages (DESIGN §2, STYLE "shape").

The order below is the pipeline as the modules implement it. Imports are read from the
source with ``ast`` (every ``import`` and ``from ... import``, inside functions too), so a
hidden upward import fails here as surely as a top-level one.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "synth"

#: Every module of the package, earliest stage first. A module may import only modules
#: listed before it. ``synth.cli`` (the command package) is last and may import anything.
ORDER = (
    "errors",
    "_arrays",
    "_native",
    "status",
    "tolerance",
    "geometry",
    "raycast_grid",
    "raycast",
    "rings",
    "environment",
    "occupancy",
    "map_import",
    "model_files",
    "robot",
    "rules",
    "simulate",
    "generate",
    "partitioning",
    "clearance",
    "transition",
    "visibility",
    "safety",
    "graph_size",
    "graph",
    "cache",
    "plan",
    "sets",
    "grid_sim",
    "certify",
    "navigate",
    "optimize",
    "nlp",
    "cycles",
    "patrol_query",
    "invariant",
    "patrol",
    "rule_plans",
    "reach",
    "funnel",
    "patrol_entry",
    "localization",
    "report",
    "plot",
    "sweep_spec",
    "sweep",
    "sweep_plot",
    "sweep_report",
    "cli",
)


#: Deliberate lazy imports of a later stage, each with its reason. Nothing else may.
ALLOWED = {
    # Notebook display (_repr_png_) of environments, graphs and plans draws with the figure stage,
    # imported only when a notebook asks, so matplotlib never loads otherwise.
    ("environment", "plot"),
    ("graph", "plot"),
    ("plan", "plot"),
}


def _module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def synth_imports(source: str) -> set[str]:
    """The ``synth`` modules a source text imports (first component below ``synth``).

    >>> sorted(synth_imports("import synth.graph\\nfrom synth.plan import Plan\\n"
    ...                      "def f():\\n    from synth import navigate"))
    ['graph', 'navigate', 'plan']
    """
    out: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            if node.module == "synth":  # from synth import graph, navigate
                names = [f"synth.{a.name}" for a in node.names]
            else:
                names = [node.module]
        else:
            continue
        for name in names:
            parts = name.split(".")
            if parts[0] == "synth" and len(parts) > 1:
                out.add(parts[1])
    return out


def upward_imports(module: str, source: str, order=ORDER) -> list[str]:
    """Imports of ``module`` that name a stage at or after its own (empty when layered).

    >>> upward_imports("graph", "from synth.navigate import plan_navigation")
    ['navigate']
    >>> upward_imports("navigate", "from synth.graph import bounce_graph")
    []
    """
    rank = {m: k for k, m in enumerate(order)}
    top = module.split(".")[0]
    if top == "cli":
        return []  # the command package is the last stage
    mine = rank[top]
    return sorted(m for m in synth_imports(source)
                  if m != top and rank.get(m, -1) >= mine and (top, m) not in ALLOWED)


def _modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        name = _module_name(path)
        if name:  # the package's own __init__ is the façade, not a stage
            yield name, path


def test_every_module_has_a_place_in_the_order():
    tops = {name.split(".")[0] for name, _ in _modules()}
    assert tops - set(ORDER) == set(), "add new modules to ORDER"
    assert set(ORDER) - tops == set(), "drop removed modules from ORDER"


@pytest.mark.parametrize("name,path", list(_modules()), ids=lambda v: str(v))
def test_no_module_imports_a_later_stage(name, path):
    assert upward_imports(name, path.read_text()) == []


def test_the_check_fails_on_an_upward_import():
    # The test above could pass vacuously if the parser missed imports: feed it real
    # module text with one upward import added, at top level and inside a function.
    src = (PACKAGE / "graph.py").read_text()
    assert upward_imports("graph", src) == []
    assert upward_imports("graph", src + "\nfrom synth.navigate import plan_navigation\n") == [
        "navigate"]
    assert upward_imports("graph", src + "\ndef f():\n    import synth.cli\n") == ["cli"]


def test_readme_module_table_lists_every_stage_in_pipeline_order():
    import re

    readme = (PACKAGE.parent / "README.md").read_text()
    table = readme[readme.index("| module | stage |"):]
    table = table[: table.index("\n\n")]
    names = [m.group(1) for m in re.finditer(r"`([a-z_]+)(?:\.py|/)`", table)]
    assert sorted(names) == sorted(ORDER), "README table and ORDER list different modules"
    assert names == [m for m in ORDER if m in names], "README table is not in pipeline order"
