"""The public API: every advertised name resolves, and the README's Python example runs and
prints what the README says it prints."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import synth

README = Path(__file__).resolve().parents[1] / "README.md"


@pytest.mark.parametrize("name", synth.__all__)
def test_every_public_name_resolves(name):
    assert getattr(synth, name) is not None


def test_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        synth.nope  # noqa: B018


def test_readme_python_example_runs_as_documented(capsys):
    """Each ``print(...)  # expected`` line of the README's Python blocks prints the text
    after the comment (a trailing ``...`` matches any continuation)."""
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert blocks, "the README has no Python example"
    for block in blocks:
        expected = [m.group(1).strip() for m in re.finditer(r"print\(.*\)\s+#\s*(.+)$",
                                                            block, flags=re.M)]
        capsys.readouterr()
        exec(compile(block, str(README), "exec"), {})
        got = capsys.readouterr().out.strip().splitlines()
        assert len(got) == len(expected)
        for line, want in zip(got, expected, strict=True):
            if want.endswith("..."):
                assert line.startswith(want[:-3]), (line, want)
            else:
                assert line == want, (line, want)


def test_no_module_shares_a_name_with_a_public_function():
    """``synth.partition`` and ``synth.localize`` are functions, in a fresh process after
    every stage module is imported too: stage modules have noun names (partitioning, localization),
    so importing one cannot bind a module over a function of the package."""
    import pkgutil
    import subprocess
    import sys
    import types

    names = [m.name for m in pkgutil.iter_modules(synth.__path__)]
    assert not set(names) & {n for n in synth.__all__ if callable(getattr(synth, n))}
    code = ("import importlib, pkgutil, synth\n"
            "for m in pkgutil.iter_modules(synth.__path__):\n"
            "    importlib.import_module('synth.' + m.name)\n"
            "from synth.localization import localize\n"
            "from synth.partitioning import partition\n"
            "assert synth.localize is localize and synth.partition is partition\n"
            "assert synth.partition(synth.load_environment('square')).n_segments == 4\n")
    subprocess.run([sys.executable, "-c", code], check=True)
    assert not isinstance(synth.partition, types.ModuleType)
