"""Seconds of synth.visibility.candidate_pairs beside the sweep as first written (issue #12).

Run: ``python benchmarks/bench_candidates.py [MAP ...] [--repeat N] [--no-reference]``

For each map (default: ``../shared/maps/warehouse.yaml`` imported with the default settings,
then partitioned), times ``candidate_pairs`` (rays shot only where the sweep's shortcut
cannot decide) and ``_candidate_pairs_reference`` (one ray per angular gap, and the pairs
by a sparse product with the segment-of-edge matrix), checks that the two matrices are
equal, and prints wall and CPU seconds (the best of N runs each), the rays each shoots
(through ``ray_shoot`` or in the compiled sweep loop),
and the machine's load average: the machine is shared, so a figure taken under load says
so beside it.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

# Run from a checkout without installing: the package lives one folder up.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import synth.raycast  # noqa: E402
from synth import visibility  # noqa: E402
from synth.model_files import load_environment  # noqa: E402
from synth.partitioning import partition  # noqa: E402

WAREHOUSE = Path(__file__).resolve().parents[2] / "shared" / "maps" / "warehouse.yaml"


def timed(fn, repeat: int):
    """(best wall s, its CPU s, result, rays shot in the last run): by ray_shoot, and by the
    compiled sweep loop where it is built (its shots less those it left to ray_shoot)."""
    best = None
    real = visibility.ray_shoot
    real_gaps = visibility._native.sweep_gaps
    rays = [0]

    def counting(*args, **kw):
        hits = real(*args, **kw)
        rays[0] += len(hits)
        return hits

    def counting_gaps(*args, **kw):
        out = real_gaps(*args, **kw)
        rays[0] += int(out[3].sum()) - len(out[4])
        return out

    for _ in range(repeat):
        rays[0] = 0
        visibility.ray_shoot = counting
        visibility._native.sweep_gaps = counting_gaps
        try:
            w, c = time.perf_counter(), time.process_time()
            out = fn()
            w, c = time.perf_counter() - w, time.process_time() - c
        finally:
            visibility.ray_shoot = real
            visibility._native.sweep_gaps = real_gaps
        if best is None or w < best[0]:
            best = (w, c, out, rays[0])
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("maps", nargs="*", default=[str(WAREHOUSE)],
                    help="model or map files (default: the shared warehouse map)")
    ap.add_argument("--repeat", type=int, default=1,
                    help="runs of each, the best kept (default 1)")
    ap.add_argument("--no-reference", action="store_true",
                    help="time the fast path only (default: both, and compare)")
    args = ap.parse_args(argv)
    print(f"python {platform.python_version()}, numpy {np.__version__}, "
          f"{platform.machine()} x {os.cpu_count()} cpus, synth.raycast from "
          f"{Path(synth.raycast.__file__).parent}")
    for path in args.maps:
        env = load_environment(path)
        part = partition(env)
        print(f"{Path(path).name}: {part.n_segments} segments, {env.n_edges} edges")
        load0 = os.getloadavg()[0]
        w, c, fast, rays = timed(lambda p=part: visibility.candidate_pairs(p), args.repeat)
        print(f"  candidate_pairs            {w:7.2f} s wall {c:7.2f} s cpu  {rays:>10,} rays"
              f"  {fast.nnz:,} pairs")
        if not args.no_reference:
            rw, rc, ref, rrays = timed(
                lambda p=part: visibility._candidate_pairs_reference(p), args.repeat)
            same = fast.shape == ref.shape and (fast != ref).nnz == 0
            print(f"  _candidate_pairs_reference {rw:7.2f} s wall {rc:7.2f} s cpu"
                  f"  {rrays:>10,} rays  {ref.nnz:,} pairs")
            print(f"  speed-up {rw / w:.2f}x wall, {rc / c:.2f}x cpu; identical: {same}")
            if not same:
                return 1
        print(f"  load average {load0:.2f} before, {os.getloadavg()[0]:.2f} after")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
