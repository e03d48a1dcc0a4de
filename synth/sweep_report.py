"""``synth report DIR``: a sweep's tables as an HTML page and a Markdown file with figures.

:func:`summarize` turns the tables written by :func:`synth.sweep.run_sweep` into plain
aggregates (per grid cell, per objective); :func:`write_report` draws them with
:mod:`synth.sweep_plot` and writes ``report.html`` (figures embedded, so the one file is
the whole report), ``report.md`` and the figures as PNG beside them.

Examples
--------
>>> import tempfile
>>> from synth.sweep import SweepOptions, run_sweep
>>> d = tempfile.mkdtemp()
>>> _ = run_sweep("star:n=8:irregularity=0.1,0.3:spikiness=0.2:seeds=0..1", d, workers=0,
...               options=SweepOptions(queries="pairs=2"))
>>> s = summarize(d)
>>> s["counts"]["ok"], len(s["grids"])
(4, 1)
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
from pathlib import Path

import numpy as np

from synth.sweep import OBJECTIVES, read_table

__all__ = ["summarize", "write_report", "EPS_GRID"]

#: Accuracies (radians) at which the share of answerable queries is reported.
EPS_GRID = tuple(float(x) for x in np.logspace(-4, 0, 41))
#: How many worst environments the report lists.
WORST = 10


def _mean(v):
    return float(np.mean(v)) if len(v) else None


def summarize(folder) -> dict:
    """The aggregates a report shows, from a sweep's folder (JSON-ready).

    Returns a dict with ``counts`` (by status), ``grids`` (per ``n`` of a star grid: the
    irregularity and spikiness values and the Fig. 15/16 cell aggregates), ``objectives``
    (per objective: answered, total, accuracies, share answerable over :data:`EPS_GRID`),
    ``gains`` (per-query ratios widest/fewest and funnel/widest), ``worst`` and ``problems``
    (files that are not environments, failed tasks).
    """
    folder = Path(folder)
    envs = read_table(folder / "environments")
    queries = read_table(folder / "queries")
    prov = json.loads((folder / "sweep.json").read_text())
    ok = [r for r in envs if r["status"] == "ok"]
    counts = {"environments": len(envs)}
    for r in envs:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    counts.setdefault("ok", 0)

    grids = {}
    stars = [r for r in envs if r["kind"] == "star"]
    for n in sorted({r["n"] for r in stars}):
        rows = [r for r in stars if r["n"] == n]
        irr = sorted({r["irregularity"] for r in rows})
        spk = sorted({r["spikiness"] for r in rows})
        agg = {k: [[None] * len(spk) for _ in irr] for k in
               ("mean_unreachable", "worst_unreachable", "mean_scc", "max_scc", "mean_wcc",
                "max_wcc", "mean_segments", "ok", "rejected")}
        for a, i in enumerate(irr):
            for b, s in enumerate(spk):
                cell = [r for r in rows if r["irregularity"] == i and r["spikiness"] == s]
                good = [r for r in cell if r["status"] == "ok"]
                agg["ok"][a][b] = len(good)
                agg["rejected"][a][b] = len(cell) - len(good)
                if not good:
                    continue
                u = [r["unreachable_fraction"] for r in good]
                agg["mean_unreachable"][a][b] = _mean(u)
                agg["worst_unreachable"][a][b] = float(max(u))
                agg["mean_scc"][a][b] = _mean([r["scc"] for r in good])
                agg["max_scc"][a][b] = int(max(r["scc"] for r in good))
                agg["mean_wcc"][a][b] = _mean([r["wcc"] for r in good])
                agg["max_wcc"][a][b] = int(max(r["wcc"] for r in good))
                agg["mean_segments"][a][b] = _mean([r["segments"] for r in good])
        grids[str(n)] = {"n": n, "irregularity": irr, "spikiness": spk, **agg}

    objectives = {}
    for obj in OBJECTIVES:
        rows = [q for q in queries if q[f"{obj}_status"] not in (None, "invalid")]
        if not rows:
            continue
        acc = [q[f"{obj}_accuracy"] for q in rows if q[f"{obj}_accuracy"] is not None]
        a = np.asarray(acc, float)
        objectives[obj] = {
            "total": len(rows), "answered": len(acc), "accuracies": acc,
            "median_accuracy": float(np.median(a)) if len(a) else None,
            "answerable": [float((a >= e).sum() / len(rows)) for e in EPS_GRID],
            "median_bounces": (float(np.median([q[f"{obj}_bounces"] for q in rows
                                                 if q[f"{obj}_bounces"] is not None]))
                               if acc else None),
        }

    def ratio(a, b):
        out, only_a = [], 0
        for q in queries:
            x, y = q[f"{a}_accuracy"], q[f"{b}_accuracy"]
            if x is not None and y is not None and y > 0:
                out.append(x / y)
            elif x is not None and y is None and q[f"{b}_status"] not in (None, "invalid"):
                only_a += 1
        return out, only_a

    gains = {}
    for a, b in (("widest", "fewest"), ("funnel", "widest")):
        if a in objectives and b in objectives:
            r, only = ratio(a, b)
            gains[f"{a} / {b}"] = {"ratios": r, "only_first": only,
                                   "median": float(np.median(r)) if r else None,
                                   "share_better": float(np.mean(np.array(r) > 1 + 1e-9))
                                   if r else None}
    worst = {
        "unreachable_fraction": sorted(ok, key=lambda r: (-r["unreachable_fraction"],
                                                          r["index"]))[:WORST],
        "scc": sorted(ok, key=lambda r: (-r["scc"], r["index"]))[:WORST],
    }
    problems = [r for r in envs if r["status"] in ("error", "failed")]
    return {"counts": counts, "grids": grids, "objectives": objectives, "gains": gains,
            "worst": worst, "problems": problems, "provenance": prov}


# --------------------------------------------------------------------------- writing
def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80)
    return buf.getvalue()


def _fmt(v, f="{:.4g}"):
    return "–" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f.format(v)


def _grid_table(grid: dict, name: str, fmt: str) -> list[list[str]]:
    head = ["irregularity \\ spikiness"] + [f"{s:g}" for s in grid["spikiness"]]
    rows = [[f"{i:.4g}"] + [_fmt(v, fmt) for v in row]
            for i, row in zip(grid["irregularity"], grid[name], strict=True)]
    return [head] + rows


def write_report(folder, out=None, *, reference: dict | None = None,
                 notes: tuple[str, ...] = ()) -> list[Path]:
    """Write ``report.html``, ``report.md`` and ``fig_*.png`` for a sweep; the paths.

    Parameters
    ----------
    folder : path
        A sweep's output folder.
    out : path, optional
        Where to write (default: ``folder``).
    reference : dict, optional
        Figures to show beside the sweep's: ``title``, ``irregularity``, ``spikiness`` and
        grids ``mean_unreachable``, ``mean_scc``, ``mean_wcc`` (e.g. the authors' own run).
    notes : tuple of str
        Sentences added to the report's first section.
    """
    from synth import sweep_plot

    s = summarize(folder)
    out = Path(out or folder)
    out.mkdir(parents=True, exist_ok=True)
    figs: list[tuple[str, str, bytes]] = []  # (file, caption, png)
    for key, g in s["grids"].items():
        figs.append((f"fig_heatmaps_n{key}.png",
                     f"Fig. 15/16 figures per cell, star polygons n = {key}",
                     _png(sweep_plot.heatmaps_figure(
                         g, irregularity=g["irregularity"], spikiness=g["spikiness"],
                         title=f"synth, n = {key}: {sum(map(sum, g['ok']))} polygons "
                               f"({sum(map(sum, g['rejected']))} rejected draws)"))))
    if reference:
        figs.append(("fig_heatmaps_reference.png", reference["title"],
                     _png(sweep_plot.heatmaps_figure(
                         reference, irregularity=reference["irregularity"],
                         spikiness=reference["spikiness"], title=reference["title"]))))
    objs = s["objectives"]
    if objs:
        acc = {k: v["accuracies"] for k, v in objs.items()}
        tot = {k: v["total"] for k, v in objs.items()}
        figs.append(("fig_accuracy_cdf.png", "CDF of the best required accuracy per objective",
                     _png(sweep_plot.accuracy_cdf_figure(acc, tot))))
        figs.append(("fig_answerable.png", "Share of queries answerable at accuracy ε",
                     _png(sweep_plot.answerable_figure(acc, tot, EPS_GRID))))
    if s["gains"]:
        figs.append(("fig_gains.png", "Per-query accuracy ratios",
                     _png(sweep_plot.gain_figure({k: v["ratios"] for k, v in
                                                  s["gains"].items()}))))
    for name, _, png in figs:
        (out / name).write_bytes(png)

    sections: list[tuple[str, list]] = []  # (heading, blocks); a block is str or table
    prov = s["provenance"]
    c = s["counts"]
    sections.append(("Sweep", [
        f"SPEC `{prov['spec']}`; {c['environments']} environments: "
        + ", ".join(f"{k} {v}" for k, v in c.items() if k != "environments") + ".",
        f"Options: {json.dumps({k: v for k, v in prov['options'].items() if k != 'query_sets'})}."
        f" Execution: {json.dumps(prov['execution'])}; this run: wall {prov['wall_s']:.0f} s, "
        f"{prov['counts']['computed']} computed, {prov['counts']['cached']} resumed.",
        f"synth {prov['versions']['synth']}, Python {prov['versions']['python']}, "
        f"{prov['machine']['cpus']} CPUs ({prov['machine']['platform']}).",
        *notes,
    ]))
    for key, g in s["grids"].items():
        blocks: list = [f"Star polygons, n = {key}. Rows irregularity, columns spikiness."]
        for name, what, fmt in (("mean_unreachable", "mean unreachable fraction", "{:.4f}"),
                                ("worst_unreachable", "worst unreachable fraction", "{:.4f}"),
                                ("mean_scc", "mean SCC", "{:.2f}"),
                                ("max_scc", "largest SCC count", "{:d}"),
                                ("mean_wcc", "mean WCC", "{:.3f}"),
                                ("mean_segments", "mean segments of P'", "{:.1f}"),
                                ("ok", "valid polygons", "{:d}"),
                                ("rejected", "rejected (invalid) draws", "{:d}")):
            blocks += [f"**{what}**", _grid_table(g, name, fmt)]
        if reference:
            for name, what in (("mean_unreachable", "reference: mean unreachable fraction"),
                               ("mean_scc", "reference: mean SCC"),
                               ("mean_wcc", "reference: mean WCC")):
                blocks += [f"**{what}** ({reference['title']})",
                           _grid_table(reference, name, "{:.4f}" if "unre" in name
                                       else "{:.2f}")]
        sections.append((f"Reachability and connectivity (n = {key})", blocks))
    if objs:
        table = [["objective", "queries", "answered", "median ε (rad)", "median bounces"]
                 + [f"share at ε={e:g}" for e in (1e-3, 1e-2, 0.05, 0.1)]]
        for k, v in objs.items():
            a = np.asarray(v["accuracies"], float)
            table.append([k, str(v["total"]), str(v["answered"]), _fmt(v["median_accuracy"]),
                          _fmt(v["median_bounces"], "{:g}")]
                         + [_fmt(float((a >= e).sum() / v["total"]), "{:.3f}")
                            for e in (1e-3, 1e-2, 0.05, 0.1)])
        blocks = [table]
        for k, v in s["gains"].items():
            blocks.append(f"{k}: median ratio {_fmt(v['median'], '{:.3f}')} over "
                          f"{len(v['ratios'])} queries answered by both, better in "
                          f"{_fmt(v['share_better'], '{:.1%}')}; answered only by the first: "
                          f"{v['only_first']}.")
        sections.append(("Best accuracy per query", blocks))
    worst_blocks: list = []
    for k, rows in s["worst"].items():
        worst_blocks += [f"**by {k}**", [["environment", "unreachable fraction", "SCC", "WCC",
                                          "segments"]]
                         + [[r["label"], f"{r['unreachable_fraction']:.4f}", str(r["scc"]),
                             str(r["wcc"]), str(r["segments"])] for r in rows]]
    sections.append(("Worst environments", worst_blocks))
    if s["problems"]:
        sections.append(("Inputs that are not environments, failed tasks",
                         [[["input", "status", "reason"]]
                          + [[r["file"] or r["label"], r["status"], r["reason"] or ""]
                             for r in s["problems"]]]))
    paths = [out / n for n, _, _ in figs]
    paths.append(_write_md(out / "report.md", sections, figs))
    paths.append(_write_html(out / "report.html", sections, figs))
    return paths


def _write_md(path: Path, sections, figs) -> Path:
    lines = ["# Sweep report", ""]
    for head, blocks in sections:
        lines += [f"## {head}", ""]
        for b in blocks:
            if isinstance(b, str):
                lines += [b, ""]
            else:
                lines += ["| " + " | ".join(b[0]) + " |", "|" + " --- |" * len(b[0])]
                lines += ["| " + " | ".join(r) + " |" for r in b[1:]] + [""]
    lines += ["## Figures", ""] + [f"![{cap}]({name})\n" for name, cap, _ in figs]
    path.write_text("\n".join(lines))
    return path


def _write_html(path: Path, sections, figs) -> Path:
    esc = html.escape
    parts = ["<!doctype html><html><head><meta charset='utf-8'><title>Sweep report</title>",
             "<style>body{font-family:sans-serif;max-width:1200px;margin:auto}"
             "table{border-collapse:collapse;font-size:12px;margin:4px 0 12px}"
             "td,th{border:1px solid #bbb;padding:2px 6px;text-align:right}"
             "img{max-width:100%}</style></head><body><h1>Sweep report</h1>"]
    for head, blocks in sections:
        parts.append(f"<h2>{esc(head)}</h2>")
        for b in blocks:
            if isinstance(b, str):
                t = esc(b)
                while "**" in t:  # the Markdown bold of the captions
                    t = t.replace("**", "<b>", 1).replace("**", "</b>", 1)
                parts.append(f"<p>{t.replace('`', '')}</p>")
            else:
                parts.append("<table><tr>" + "".join(f"<th>{esc(h)}</th>" for h in b[0])
                             + "</tr>" + "".join("<tr>" + "".join(f"<td>{esc(x)}</td>"
                                                                  for x in r) + "</tr>"
                                                 for r in b[1:]) + "</table>")
    parts.append("<h2>Figures</h2>")
    for name, cap, png in figs:
        data = base64.b64encode(png).decode()
        parts.append(f"<figure><img alt='{esc(cap)}' src='data:image/png;base64,{data}'>"
                     f"<figcaption>{esc(cap)} ({esc(name)})</figcaption></figure>")
    parts.append("</body></html>")
    path.write_text("\n".join(parts))
    return path
