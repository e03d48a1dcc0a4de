"""Speed of the bounce graph's certification (``synth.safety._certify``) on the warehouse.

The candidate arrays the graph build of the whole warehouse, imported at ``simplify=0.09``
(6,559 segments), certifies (``synth.graph._certify_all``, which calls ``_certify`` on spans of
them) are captured once as one ``_certify`` call's arguments (the build is stopped there) and
pickled (``--cache``); then ``_certify`` is timed on them at clearance 0 and at the default
clearance (the import's Hausdorff distance, 0.09 m), each in a fresh process, ``--reps``
times, the best kept. ``--before PATH`` also times the ``synth`` package found under PATH
(e.g. a checkout of the main branch) on the same arrays, in the same run, and checks that
its ``cert`` array, and ``lo`` and ``hi`` on the certified rows, are equal to this
checkout's (``np.array_equal``; uncertified rows' bounds mean nothing).

Usage: ``python benchmarks/bench_certify.py [--before /work/main] [--reps 2]
[--cache /tmp/warehouse_certify.pkl] [--simplify 0.09]``; report
``benchmarks/reports/bench_certify.txt`` (``bench_certify_default.txt`` with ``--simplify 0.03``).
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
REPORT = ROOT / "benchmarks" / "reports" / "bench_certify.txt"

CAPTURE = r"""
import pickle, sys
import synth.graph as g
from synth.map_import import import_map

class Stop(Exception):
    pass

def grab(env, todo, *rest, **kw):
    # All the build's candidates as one _certify call (the build certifies them in spans).
    (e, u0, u1), ci, cj, clo, chi, corners_only = todo
    args = (e[ci], u0[ci], u1[ci], e[cj], u0[cj], u1[cj], clo, chi, corners_only)
    with open(sys.argv[2], "wb") as fh:
        pickle.dump((env.with_clearance(0.0), args, {"whole_segments": True}), fh, protocol=5)
    raise Stop

imp = import_map(sys.argv[1], simplify=float(sys.argv[3]))
g._certify_all = grab
try:
    # At clearance 0: every facing pair long enough for an interval at 0 (a clearance build
    # asks only for the pairs of segments longer than 2 D).
    g.bounce_graph(imp.env.with_clearance(0.0), max_arcs=None, workers=1)
except Stop:
    pass
with open(sys.argv[2] + ".D", "w") as fh:
    fh.write(repr(float(imp.hausdorff)))
"""

TIME = r"""
import pickle, sys, time
import numpy as np
from synth.safety import _certify
env, args, kw = pickle.load(open(sys.argv[1], "rb"))
env = env.with_clearance(float(sys.argv[2]))
t = time.perf_counter()
lo, hi, cert = _certify(env, *args, **kw)
print(time.perf_counter() - t, len(cert), int(cert.sum()))
np.savez(sys.argv[3], lo=lo, hi=hi, cert=cert)
"""


def _run(code: str, package: Path, *argv: str) -> str:
    # Run outside any checkout: ``python -c`` puts the working folder first on the path.
    env = dict(os.environ, PYTHONPATH=str(package))
    out = subprocess.run([sys.executable, "-c", code, *argv], env=env, check=True,
                         capture_output=True, text=True, cwd=tempfile.gettempdir())
    return out.stdout


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--before", type=Path, default=None,
                    help="a folder holding another synth package to time too (default none)")
    ap.add_argument("--reps", type=int, default=2,
                    help="timed runs per case, the best kept (default 2)")
    ap.add_argument("--cache", type=Path, default=None,
                    help="pickle of the captured candidates, made when absent (default a "
                    "temporary file)")
    ap.add_argument("--simplify", type=float, default=0.09, metavar="M",
                    help="the import's simplification bound (default 0.09; 0.03 is the default "
                         "one-pixel import, 8.7M candidates, report bench_certify_default.txt)")
    a = ap.parse_args()
    report = REPORT if a.simplify == 0.09 else REPORT.with_name("bench_certify_default.txt"
                                                                if a.simplify == 0.03 else
                                                                f"bench_certify_{a.simplify:g}.txt")
    maps = SHARED / "maps" / "warehouse.yaml"
    if not maps.exists():
        print(f"# {maps} not present: nothing to measure")
        return
    tmp = Path(tempfile.mkdtemp(prefix="bench-certify-"))
    cache = a.cache or tmp / "candidates.pkl"
    if not cache.exists():
        _run(CAPTURE, ROOT, str(maps), str(cache), repr(a.simplify))
    D = float(Path(str(cache) + ".D").read_text())
    import numpy as np

    import synth

    lines = [f"# synth {synth.__version__}, numpy {np.__version__}, python "
             f"{platform.python_version()}, {os.cpu_count()} cores (shared machine: best of "
             f"{a.reps})",
             f"# warehouse, import_map(simplify={a.simplify:g}): the graph's candidates, "
             "_certify alone"]
    for clearance in (0.0, D):
        best = {}
        for label, pkg in (("after", ROOT), ("before", a.before)):
            if pkg is None:
                continue
            times = []
            for _ in range(a.reps):
                out = tmp / f"{label}_{clearance:g}.npz"
                t, n, c = _run(TIME, pkg, str(cache), repr(clearance), str(out)).split()
                times.append(float(t))
            best[label] = min(times)
            text = f"  clearance {clearance:.4g} m, {label}: {best[label]:.2f} s " \
                   f"({int(n):,} candidates, {int(c):,} certified)"
            print(text, flush=True)
            lines.append(text)
        if "before" in best:
            got, want = (np.load(tmp / f"{k}_{clearance:g}.npz") for k in ("after", "before"))
            # lo and hi mean something only where cert holds (synth.safety._certify).
            ok = want["cert"]
            same = np.array_equal(got["cert"], ok) and all(
                np.array_equal(got[k][ok], want[k][ok]) for k in ("lo", "hi"))
            gain = best["before"] / best["after"]
            text = (f"  clearance {clearance:.4g} m: speed-up {gain:.2f}x, certified rows "
                    f"and their intervals equal: {same}")
            print(text, flush=True)
            lines.append(text)
    report.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
