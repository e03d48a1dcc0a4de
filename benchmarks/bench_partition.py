"""Speed of the boundary partition (paper Algorithm 1) on the shared warehouse map.

The warehouse imported three ways (the default, ``simplify=0.03``; coarser,
``simplify=0.09, min_area=0.03`` as ``bench_graph.py``'s coarse case; and at the exact pixel
boundary, ``simplify=0``): per import its vertices and segments, and the seconds of one
:func:`synth.partitioning.partition` after a warm-up one, in fresh processes, with this code
and (``--before PATH``) with the synth under PATH, alternately ``--pairs`` times: on
machines whose speed drifts within minutes, alternating pairs say more than two runs
minutes apart. The partitions of the two codes are compared (segment ends, edges and
offsets), so a speed-up that changed the answer shows.

Usage: ``python benchmarks/bench_partition.py [--before /work/main] [--pairs 3]``
(report: ``benchmarks/reports/bench_partition.txt``). Needs ``../shared/maps``; says so and
stops when absent.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

SHARED = Path(__file__).resolve().parents[2] / "shared"
REPO = Path(__file__).resolve().parents[1]

#: The imports: name, import_map keywords (None: load_environment, the CLI's default).
IMPORTS = (("default (simplify 0.03 m)", None),
           ("coarse (simplify 0.09 m, min_area 0.03)", {"simplify": 0.09, "min_area": 0.03}),
           ("pixel boundary (simplify 0)", {"simplify": 0.0}))

#: Run in a fresh process with a synth on its path: prints vertices, segments, seconds and a
#: hash of the partition's arrays.
_ONE = """
import hashlib, json, sys, time
sys.path.insert(0, sys.argv[1])
import numpy as np
import synth
assert synth.__file__.startswith(sys.argv[1]), synth.__file__
from synth.map_import import import_map
from synth.model_files import load_environment
from synth.partitioning import partition
kw = json.loads(sys.argv[3])
env = load_environment(sys.argv[2]) if kw is None else import_map(sys.argv[2], **kw).env
partition(env)
t = time.perf_counter()
p = partition(env)
t = time.perf_counter() - t
h = hashlib.sha256()
for a in (p.seg_start, p.seg_end, p.seg_edge, p.seg_offset):
    h.update(np.ascontiguousarray(a).tobytes())
print(env.n_edges, p.n_segments, t, h.hexdigest()[:16])
"""


def one(path, wh: Path, kw) -> tuple[int, int, float, str]:
    """:data:`_ONE` with the synth under ``path``: (vertices, segments, seconds, hash)."""
    out = subprocess.run([sys.executable, "-c", _ONE, str(path), str(wh), json.dumps(kw)],
                         check=True, capture_output=True, text=True,
                         env={**os.environ, "SYNTH_WORKERS": "1"}).stdout.split()
    return int(out[0]), int(out[1]), float(out[2]), out[3]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", metavar="PATH", help="also time the synth under PATH")
    ap.add_argument("--pairs", type=int, default=3, metavar="N",
                    help="alternating fresh processes per import (default 3)")
    args = ap.parse_args()
    wh = SHARED / "maps" / "warehouse.yaml"
    if not wh.exists():
        print(f"# {wh} not present: nothing to measure")
        return
    print(f"# synth under {REPO}" + (f", before: {args.before}" if args.before else "")
          + f"; {os.cpu_count()} cores; partition seconds after a warm-up one, fresh processes")
    for name, kw in IMPORTS:
        ts, bs, hashes = [], [], set()
        for _ in range(max(1, args.pairs)):
            if args.before:
                _n, _m, tb, hb = one(args.before, wh, kw)
                bs.append(tb)
                hashes.add(hb)
            n, m, t, h = one(REPO, wh, kw)
            ts.append(t)
            hashes.add(h)
        line = (f"{name:>40}: {n:>5} vertices, {m:>7,} segments; "
                + ", ".join(f"{t:.2f}" for t in ts) + f" s (mean {np.mean(ts):.2f})")
        if bs:
            line += ("; before " + ", ".join(f"{t:.2f}" for t in bs)
                     + f" s (mean {np.mean(bs):.2f}, {np.mean(ts) / np.mean(bs):.2f}x); "
                     + ("same partition" if len(hashes) == 1 else "PARTITIONS DIFFER"))
        print(line, flush=True)


if __name__ == "__main__":
    main()
