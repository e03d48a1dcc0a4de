"""Shared fixtures: built-in models by name, and the reference corpus outside the repository."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest
from hypothesis import settings

from synth.environment import Environment

# The default run draws the same examples every time, so CI on a fresh checkout cannot turn
from synth.model_files import load_environment, model_names

# red by luck; `pytest --hypothesis-profile=explore` draws new ones each run to look for
# failures, which then belong in an @example.
settings.register_profile("repeatable", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False)
settings.load_profile("repeatable")

# Graphs the CLI caches go to a folder of this run, never to the user's ~/.cache/synth.
os.environ["SYNTH_CACHE"] = tempfile.mkdtemp(prefix="synth-test-cache-")

#: The repository's parent folder holds ``shared/`` (paper, design notes, reference corpus).
SHARED_DIR = Path(__file__).resolve().parents[2] / "shared"

#: Built-in models that must be convex (Lemma 3 / Theorem 1 tests run on them).
CONVEX_MODELS = ("square", "pentagon", "heptagon")


@pytest.fixture(scope="session")
def load_model():
    """Factory: ``load_model(name)`` returns the built-in model ``name`` (cached)."""
    cache: dict[str, Environment] = {}

    def load(name: str) -> Environment:
        if name not in cache:
            cache[name] = load_environment(name)
        return cache[name]

    return load


@pytest.fixture(scope="session")
def graphs(load_model):
    """Factory: ``graphs(name)`` is the bounce graph of built-in model ``name``, built once
    per test session and shared (the queries never modify a graph; tests check that)."""
    from synth.graph import bounce_graph

    cache: dict = {}

    def get(name: str):
        if name not in cache:
            cache[name] = bounce_graph(load(name))
        return cache[name]

    load = load_model
    return get


@pytest.fixture(scope="session", params=model_names())
def any_model(request, load_model) -> Environment:
    """Every built-in model, one test case each."""
    return load_model(request.param)


@pytest.fixture(scope="session", params=CONVEX_MODELS)
def convex_model(request, load_model) -> Environment:
    """The convex built-in models."""
    return load_model(request.param)


@pytest.fixture(scope="session")
def two_rooms(load_model) -> Environment:
    """The paper's two rooms and corridor (Figs. 11-13)."""
    return load_model("two_rooms")


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """``../shared`` next to the repository; skips when absent (e.g. a bare checkout)."""
    if not SHARED_DIR.is_dir():
        pytest.skip(f"shared folder not present at {SHARED_DIR}")
    return SHARED_DIR


@pytest.fixture(scope="session")
def reference_dir(shared_dir) -> Path:
    """The reference corpus ``../shared/corpus`` (models + reference figures), or skip."""
    corpus = shared_dir / "corpus"
    if not (corpus / "models").is_dir():
        pytest.skip(f"reference corpus not present at {corpus}")
    return corpus
