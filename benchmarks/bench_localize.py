"""Localisation from the whole boundary: bounces, final pieces, search time, simulation check.

For the built-in models and the corpus polygons where the coarse constant grid finds nothing
(issue 15.4), at ε = 0.01 × size: the sequenced strategy (single piece: total bounces, the
contract / merge phases, the final piece's length, seconds) and the constant one (bounces,
final pieces, seconds), each checked by 10,000 simulated robots from the whole boundary
(``synth.simulate.run_schedule``, a fresh draw in every interval): ``outside`` counts robots
that end outside the final pieces (must be 0). Provenance (versions, machine) is printed first.

Usage: ``python benchmarks/bench_localize.py [--models two_rooms office ...] [--no-corpus]``
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import numpy as np

import synth
from synth.localization import localize
from synth.model_files import load_environment
from synth.simulate import run_schedule

SEED = 0
MODELS = ("two_rooms", "office", "l_shape", "heptagon", "doorway", "simple_bit", "two_holes",
          "comb", "square", "pentagon")
CORPUS = Path(__file__).resolve().parents[2] / "shared" / "corpus" / "models"
#: The corpus polygons where the coarse constant grid alone finds nothing at ε = 0.01 × size.
CORPUS_CASES = ("map_hallway", "map_thintriangle", "map_thintriangle2", "map_tworooms",
                "map_tworooms2", "map_tworoomsgp", "rand_star_literal_n10_irr0.1_spk0.1_seed0",
                "rand_star_scaled_n10_irr0.1_spk0.1_seed0")


def outside(env, loc, robots=10_000, seed=SEED):
    """Simulated robots from the whole boundary that end outside every final piece."""
    rng = np.random.default_rng(seed)
    per = rng.multinomial(robots, env.edge_length / env.edge_length.sum())
    tol = 1e-6 * env.scale
    bad = 0
    for e, m in enumerate(per.tolist()):
        if m == 0:
            continue
        r = run_schedule(env, start_edge=e, start_positions=(0.0, float(env.edge_length[e])),
                         intervals=list(loc.intervals), robots=m, seed=seed + e)
        E, P = r.edges[:, -1], r.positions[:, -1]
        inside = np.zeros(m, dtype=bool)
        for f, a, b in loc.final:
            inside |= (E == f) & (P >= a - tol) & (P <= b + tol)
        bad += int((~inside | ~r.alive).sum())
    return bad


def row(name, env):
    eps = 0.01 * env.scale
    out = [f"{name:42s} {env.n_edges:4d} {eps:7.2f}"]
    for constant in (False, True):
        t = time.perf_counter()
        loc = localize(env, epsilon=eps, constant=constant)
        dt = time.perf_counter() - t
        if loc.found and loc.bounces:
            phases = "/".join(str(k) for _, k in loc.phases) if loc.phases else "-"
            longest = max(p.length for p in loc.final)
            out.append(f"{loc.status:10s} {loc.bounces:4d} {phases:>7s} {len(loc.final):4d} "
                       f"{longest:7.3f} {dt:7.1f} {outside(env, loc):4d}")
        else:
            out.append(f"{loc.status:10s} {'-':>4s} {'-':>7s} {'-':>4s} {'-':>7s} {dt:7.1f} "
                       f"{'-':>4s}")
    return "  ".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="*", default=list(MODELS), help="built-in models")
    ap.add_argument("--no-corpus", action="store_true", help="skip the corpus polygons")
    args = ap.parse_args()
    print(f"synth {synth.__version__}, numpy {np.__version__}, python "
          f"{platform.python_version()}, {platform.machine()}, {os.cpu_count()} cpus, "
          f"seed {SEED}; epsilon = 0.01 x size")
    head = "status     N   con/mrg  pcs longest   sec  out"
    print(f"{'model':42s} {'n':>4s} {'eps':>7s}  sequenced: {head}  constant: {head}")
    for name in args.models:
        print(row(name, load_environment(name)), flush=True)
    if not args.no_corpus and CORPUS.is_dir():
        for name in CORPUS_CASES:
            print(row(name, load_environment(CORPUS / f"{name}.json")), flush=True)


if __name__ == "__main__":
    main()
