"""Issue 14: every JSON file the CLI writes describes itself and matches its schema.

The schemas in ``docs/schemas/`` use a small subset of JSON Schema (type, required,
properties, items, enum, const, minItems, maxItems, $ref to a sibling file); the validator
below implements exactly that subset, so the test needs no extra dependency.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from synth.cli import main
from synth.cli.common import ANGLE_CONVENTION

SCHEMAS = Path(__file__).resolve().parents[1] / "docs" / "schemas"
_TYPES = {"object": dict, "array": list, "string": str, "boolean": bool, "null": type(None)}


def _is(value, t: str) -> bool:
    if t == "integer":
        return isinstance(value, int) and not isinstance(value, bool)
    if t == "number":
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    return isinstance(value, _TYPES[t])


def validate(value, schema: dict, where: str = "$") -> list[str]:
    """Errors of ``value`` against ``schema`` (the subset above); empty when valid.

    >>> validate({"a": 1}, {"type": "object", "required": ["a", "b"]})
    ["$: missing 'b'"]
    >>> validate([1, "x"], {"type": "array", "items": {"type": "integer"}})
    ['$[1]: expected integer, got str']
    """
    if "$ref" in schema:
        schema = json.loads((SCHEMAS / schema["$ref"].split("#")[0]).read_text())
    errs: list[str] = []
    types = schema.get("type")
    if types is not None:
        types = [types] if isinstance(types, str) else types
        if not any(_is(value, t) for t in types):
            return [f"{where}: expected {' or '.join(types)}, got {type(value).__name__}"]
    if "const" in schema and value != schema["const"]:
        errs.append(f"{where}: expected {schema['const']!r}, got {value!r}")
    if "enum" in schema and value not in schema["enum"]:
        errs.append(f"{where}: {value!r} is not one of {schema['enum']}")
    if isinstance(value, dict):
        errs += [f"{where}: missing {k!r}" for k in schema.get("required", []) if k not in value]
        for k, sub in schema.get("properties", {}).items():
            if k in value:
                errs += validate(value[k], sub, f"{where}.{k}")
    if isinstance(value, list):
        if len(value) < schema.get("minItems", 0):
            errs.append(f"{where}: fewer than {schema['minItems']} items")
        if len(value) > schema.get("maxItems", len(value)):
            errs.append(f"{where}: more than {schema['maxItems']} items")
        if "items" in schema:
            for k, item in enumerate(value):
                errs += validate(item, schema["items"], f"{where}[{k}]")
    return errs


def _written(tmp_path, capsys):
    """Run every command that writes JSON; yield (what, data)."""
    t = tmp_path
    runs = {
        "show": ["show", "two_holes", "--json", str(t / "show.json")],
        "generate": ["generate", "star", "--n", "12", "--out", str(t / "gen.json")],
        "plan": ["plan", "two_rooms", "--start", "0", "--goal", "16", "--objective",
                 "widest", "--json", str(t / "plan.json")],
        "plan-funnel": ["plan", "doorway", "--start", "e0", "--goal", "e6", "--objective",
                        "funnel", "--max-bounces", "4", "--json", str(t / "funnel.json")],
        "patrol": ["patrol", "pentagon", "--edges", "0,1,2,3,4", "--json",
                   str(t / "patrol.json")],
        "localize": ["localize", "square", "--epsilon", "1", "--json", str(t / "loc.json")],
        "analyze": ["analyze", "l_shape", "--json", str(t / "graph.json")],
        "rollout": ["simulate", "square", "--rule", "fixed", "--theta", "0.4", "--start",
                    "0:30", "--bounces", "3", "--json", str(t / "roll.json")],
    }
    for what, argv in runs.items():
        assert main(argv) in (0, 1), what
        capsys.readouterr()
        yield what, json.loads(Path(argv[-1]).read_text())
    assert main(["simulate", str(t / "plan.json"), "--robots", "100", "--json",
                 str(t / "sim.json")]) == 0
    capsys.readouterr()
    yield "simulate", json.loads((t / "sim.json").read_text())


def test_every_cli_json_is_self_describing_and_valid(tmp_path, capsys):
    seen = set()
    for what, data in _written(tmp_path, capsys):
        assert data["synth_version"] and data["units"] == "model units", what
        assert data["angles"] == ANGLE_CONVENTION, what
        schema_file = SCHEMAS / f"{data['kind']}.schema.json"
        assert schema_file.is_file(), (what, data["kind"])
        errors = validate(data, json.loads(schema_file.read_text()))
        assert errors == [], (what, errors[:5])
        seen.add(data["kind"])
    assert seen == {p.name.split(".")[0] for p in SCHEMAS.glob("*.schema.json")} - {
        "environment-object"}


def test_the_validator_rejects_a_broken_plan(tmp_path, capsys):
    data = dict(_written(tmp_path, capsys))["plan"]
    schema = json.loads((SCHEMAS / "navigation.schema.json").read_text())
    del data["stages"][0]["actions"]
    data["status"] = "great"
    errs = validate(data, schema)
    assert "$.stages[0]: missing 'actions'" in errs
    assert any(e.startswith("$.status: 'great' is not one of") for e in errs)


@pytest.mark.parametrize("units", ["m", "mm"])
def test_units_travel_from_the_model_to_the_plan(tmp_path, capsys, units):
    model = tmp_path / "room.json"
    model.write_text(json.dumps({"outer": [[0, 0], [10, 0], [10, 10], [0, 10]],
                                 "units": units}))
    out = tmp_path / "p.json"
    assert main(["plan", str(model), "--start", "0", "--goal", "2", "--json", str(out),
                 "--objective", "widest"]) == 0
    capsys.readouterr()
    data = json.loads(out.read_text())
    assert data["units"] == units and data["environment"]["units"] == units
