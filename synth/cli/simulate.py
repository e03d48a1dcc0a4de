"""``synth simulate``: Monte Carlo rollouts of a bounce rule, or of a plan file.

``synth simulate MODEL --rule KIND (--theta T | --interval LO HI | --heading H) --start SEG[:POS]
--bounces K [--robots M] [--seed S] [--json OUT] [--plot OUT]`` rolls robots out under one
bounce rule and prints robot 0's contacts. ``synth simulate PLAN.json [--robots M] [--seed S]
[--json OUT] [--plot OUT]`` re-checks a plan file and simulates robots executing it
(:func:`run_plan_file`); :func:`is_plan_file` tells the two apart.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from collections import Counter
from pathlib import Path

import numpy as np

from synth import __version__
from synth.certify import certify_localization, certify_plan, simulate_plan
from synth.cli.common import (
    angle,
    load_model,
    nonneg_int,
    positive_int,
    save_plot,
    write_json,
)
from synth.cli.graph_options import add_quiet, progress_for
from synth.cli.plan import format_plan_table
from synth.environment import Environment
from synth.errors import InvalidQueryError
from synth.localization import Localization
from synth.partitioning import partition
from synth.plan import load_plan
from synth.rules import RULE_KINDS, Rule
from synth.simulate import rollout, run_schedule

#: Laps of a patrol file's cycle that ``synth simulate PLAN.json`` flies by default.
PATROL_LAPS = 20

__all__ = ["add_parser", "run", "is_plan_file", "run_plan_file", "run_localization_file",
           "FILE_KINDS"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``simulate`` to an argparse subparsers object; returns its parser."""
    p = subparsers.add_parser(
        "simulate", help="Monte Carlo rollout of a bounce rule, or of a plan file",
        description="synth simulate MODEL --rule ... runs a bounce rule; "
                    "synth simulate PLAN.json [--robots M] validates a plan.")
    p.add_argument("model", metavar="MODEL|PLAN.json",
                   help="model file or built-in model name, or a plan file")
    p.add_argument("--rule", choices=RULE_KINDS,
                   help="bounce rule (docs/queries.md); required for a model, no default; "
                        "ignored for a plan file")
    p.add_argument("--theta", type=angle, metavar="T",
                   help="rule angle in (0, pi), radians from the wall's direction (no "
                        "default: give --theta or --interval)")
    p.add_argument("--interval", type=angle, nargs=2, metavar=("LO", "HI"),
                   help="non-deterministic rule: draw theta uniformly from [LO, HI] radians "
                        "per bounce (no default: give --theta or --interval)")
    p.add_argument("--start", metavar="SEG:POS",
                   help="segment id of P' and arc length on it in model units; SEG alone "
                        "spreads the robots uniformly over the segment (required for a "
                        "model, no default)")
    p.add_argument("--heading", type=angle, metavar="H",
                   help="launch heading in (0, pi) relative to the start segment "
                        "(default: drawn from the rule)")
    p.add_argument("--bounces", type=nonneg_int, metavar="K",
                   help="bounces to simulate (required for a model, no default; a plan file "
                        "runs its own stages)")
    p.add_argument("--robots", type=positive_int, default=None, metavar="M",
                   help="robots (default 1 for a rule, 10000 for a plan)")
    p.add_argument("--seed", type=nonneg_int, default=0, metavar="S",
                   help="random seed of positions and actions (default 0)")
    p.add_argument("--laps", type=positive_int, default=PATROL_LAPS, metavar="N",
                   help="patrol files: laps of the cycle flown after the entry stages, in "
                        f"laps (default {PATROL_LAPS}; ignored for other plans)")
    p.add_argument("--json", metavar="OUT", help="write all contacts (a rule) or the "
                   "verdict (a plan file) as JSON (default: not written; - for standard "
                   "output)")
    p.add_argument("--plot", metavar="OUT", help="write a figure of the rollouts (.png, .svg "
                   "or .pdf; default: not drawn)")
    add_quiet(p)
    return p


def run(args: argparse.Namespace) -> int:
    """Run ``synth simulate``: a plan file (:func:`run_plan_file`) or a rule rollout (0)."""
    if is_plan_file(args.model):
        return run_plan_file(args)
    for flag, value in (("--rule", args.rule), ("--start", args.start),
                        ("--bounces", args.bounces)):
        if value is None:
            raise InvalidQueryError(f"simulate {args.model}: {flag} is required for a model")
    args.robots = args.robots or 1
    env = load_model(args.model)
    part = partition(env)
    seg, pos = _parse_start(args.start, part)
    if args.rule == "specular":
        if args.interval is not None:
            raise InvalidQueryError("--interval: the specular rule takes no interval")
        rule = Rule("specular")
        heading = args.heading if args.heading is not None else args.theta
        if heading is None:
            raise InvalidQueryError("--rule specular needs --heading (or --theta) to launch")
    else:
        if (args.theta is None) == (args.interval is None):
            raise InvalidQueryError(f"--rule {args.rule} needs exactly one of --theta, --interval")
        interval = tuple(args.interval) if args.interval is not None else None
        if interval is not None and interval[0] > interval[1]:
            raise InvalidQueryError(f"--interval {interval[0]:g} {interval[1]:g}: LO > HI")
        rule = Rule(args.rule, theta=args.theta, interval=interval)
        heading = args.heading
    # A stream of its own for the start positions: the rollout draws its angles from
    # default_rng(seed), and sharing it would tie each robot's position to its first angle.
    rng = np.random.default_rng([args.seed, 1])
    length = float(part.seg_length[seg])
    seg_pos = (np.full(args.robots, pos) if pos is not None
               else rng.uniform(0.0, length, args.robots))
    edge = int(part.seg_edge[seg])
    cb, stop = progress_for(args)
    try:
        result = rollout(env, rule, start_edge=edge,
                         start_positions=part.seg_offset[seg] + seg_pos,
                         first_heading=heading, bounces=args.bounces, seed=args.seed,
                         progress=cb)
    finally:
        stop()
    _print_rollout(env, part, result)
    if args.json:
        write_json(args.json, _rollout_json(env, part, result, args, rule, seg, seg_pos))
    if args.plot:
        save_plot(args.plot, "plot_rollouts", env, result, partition=part)
    return 0


def _parse_start(text: str, part) -> tuple[int, float | None]:
    """``SEG:POS`` (a point) or ``SEG`` (the whole segment) on the partition P'."""
    seg_text, _, pos_text = text.partition(":")
    try:
        seg = int(seg_text)
    except ValueError:
        raise InvalidQueryError(f"--start {text!r}: SEG must be an integer segment id") from None
    try:
        seg = part.check_segment(seg)
    except InvalidQueryError as exc:
        raise InvalidQueryError(f"--start {text}: {exc}") from None
    if not pos_text:
        return seg, None
    try:
        pos = float(pos_text)
    except ValueError:
        raise InvalidQueryError(f"--start {text!r}: POS must be a number") from None
    length = float(part.seg_length[seg])
    if not (math.isfinite(pos) and 0.0 <= pos <= length):
        raise InvalidQueryError(
            f"--start {text}: position {pos:g} is outside segment {seg} (length {length:g})"
        )
    return seg, pos


def _segments_of(part, rollout) -> tuple[np.ndarray, np.ndarray]:
    """Segments of P' and positions on them for every live contact (-1 / NaN otherwise)."""
    m, k1 = rollout.edges.shape
    segs = np.full((m, k1), -1, dtype=np.int64)
    spos = np.full((m, k1), np.nan)
    live = rollout.edges >= 0
    if live.any():
        s, p = part.from_edge_positions(rollout.edges[live], rollout.positions[live])
        segs[live], spos[live] = s, p
    return segs, spos


def _print_rollout(env: Environment, part, rollout) -> None:
    segs, spos = _segments_of(part, rollout)
    print(f"robot 0: {rollout.bounces} bounces")
    print(f"{'k':>4} {'seg':>5} {'pos':>11} {'edge':>5} {'x':>12} {'y':>12} {'heading':>9}")
    for k in range(rollout.bounces + 1):
        if rollout.edges[0, k] < 0:
            print(f"{k:>4}  (escaped)")
            break
        x, y = rollout.points[0, k]
        h = rollout.headings[0, k]
        edge = env.edge_name(int(rollout.edges[0, k]))  # the user's id
        print(f"{k:>4} {segs[0, k]:>5} {spos[0, k]:>11.5g} {edge:>5} "
              f"{x:>12.6g} {y:>12.6g} {h:>9.5f}")
    alive = int(rollout.alive.sum())
    print(f"robots: {rollout.robots}, alive: {alive}, escaped: {rollout.robots - alive}")
    final = Counter(segs[rollout.alive, -1].tolist())
    common = ", ".join(f"{s}: {c}" for s, c in final.most_common(5))
    print(f"final segment (count): {common if common else '-'}")


def _rollout_json(env, part, rollout, args, rule, seg, seg_pos) -> dict:
    segs, spos = _segments_of(part, rollout)

    def clean(a):  # JSON has no NaN: use null
        return [[None if not np.isfinite(v) else float(v) for v in row] for row in a]

    return {
        "kind": "rollout",
        "synth_version": __version__,
        "environment": env.to_dict(),
        "rule": {"kind": rule.kind, "theta": rule.theta,
                 "interval": list(rule.interval) if rule.interval else None},
        "start": {"segment": seg, "positions": [float(p) for p in seg_pos],
                  "heading": args.heading},
        "bounces": rollout.bounces,
        "robots": rollout.robots,
        "seed": args.seed,
        "alive": rollout.alive.tolist(),
        "segments": segs.tolist(),
        "segment_positions": clean(spos),
        "edges": rollout.edges.tolist(),
        "edge_positions": clean(rollout.positions),
        "headings": clean(rollout.headings),
        "points": [clean(p) for p in rollout.points],
    }


#: The file kinds ``synth simulate FILE`` re-checks.
FILE_KINDS = ("navigation", "patrol", "localization")


def is_plan_file(path) -> bool:
    """True when ``path`` is a JSON file holding a plan, patrol or localisation record (a
    ``"kind"`` key and ``"stages"`` or ``"final"``): how ``synth simulate`` tells ``PLAN.json``
    from a model.

    Examples
    --------
    >>> is_plan_file("square"), is_plan_file("no/such/plan.json")
    (False, False)
    """
    p = Path(str(path))
    if p.suffix.lower() != ".json" or not p.is_file():
        return False
    try:
        data = json.loads(p.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return False
    return isinstance(data, dict) and "kind" in data and ("stages" in data or "final" in data)


def run_plan_file(args: argparse.Namespace) -> int:
    """Run ``synth simulate FILE [--robots M] [--seed S] [--json OUT] [--plot OUT]``.

    Re-certifies what the file says, never its ``certified`` field: prints the certificate's
    verdict first, then the plan table (whose ``certified`` line is the verdict just
    computed), then the simulation. Returns 0 when the certificate passes and every simulated
    robot succeeds, 1 otherwise. Navigation, funnel and patrol files are stage plans
    (:func:`synth.plan.load_plan`); a localisation file is checked by
    :func:`run_localization_file`.
    """
    path = args.model
    data = json.loads(Path(path).read_text())
    if data.get("kind") == "localization":
        return run_localization_file(args, data)
    if data.get("kind") not in FILE_KINDS:
        raise InvalidQueryError(f"{path}: kind {data.get('kind')!r} is not a file synth "
                                f"simulate checks ({', '.join(FILE_KINDS)})")
    plan = load_plan(path)
    if not plan.found:
        raise InvalidQueryError(f"{path}: the plan has no stage (status {plan.status}: "
                                f"{plan.reason})")
    robots = args.robots or 10000
    seed = args.seed or 0
    failures = certify_plan(plan)
    claimed = bool(data.get("certified", False))
    plan = dataclasses.replace(plan, certified=not failures)
    print(f"certificate: {'ok' if not failures else 'FAILED: ' + '; '.join(failures)}"
          + ("" if claimed == (not failures) else
             f" (the file claims certified: {'yes' if claimed else 'no'})"))
    print(format_plan_table(plan))
    laps = int(getattr(args, "laps", None) or PATROL_LAPS)
    cb, stop = progress_for(args)
    try:
        sim = simulate_plan(plan, robots=robots, seed=seed, laps=laps, progress=cb)
    finally:
        stop()
    reached = int(sim.reached.sum())
    if plan.kind == "patrol":
        print(f"patrol: {int(plan.extra.get('entry', {}).get('stages', 0))} entry stage(s), "
              f"then {laps} laps of the cycle; followed the plan = every contact of every lap "
              "in its stage's set")
    ruled = "" if plan.rule == "fixed" else f" ({plan.rule} rule)"
    print(f"robots {sim.robots}{ruled}, seed {seed}: reached goal {reached} "
          f"({reached / sim.robots:.2%}), followed the plan {int(sim.on_plan.sum())}, "
          f"failures {sim.failures}")
    ok = not failures and sim.failures == 0
    print(f"verdict: {'ok' if ok else 'FAILED'}"
          + ("" if ok else " (the certificate failed)" if failures
             else " (simulated robots failed)"))
    out = getattr(args, "json", None)
    if out:
        write_json(out, {"kind": "simulation", "plan": str(path), "plan_kind": plan.kind,
                         "robots": int(sim.robots), "seed": int(seed),
                         "reached_goal": reached, "followed_plan": int(sim.on_plan.sum()),
                         "failures": int(sim.failures), "certificate": failures,
                         "certified": not failures, "ok": ok,
                         "units": plan.environment.units})
    if args.plot:
        save_plot(args.plot, "plot_plan_simulation", plan, sim)
    return 0 if ok else 1


def run_localization_file(args: argparse.Namespace, data: dict) -> int:
    """Check a localisation file (kind ``localization``, :meth:`Localization.to_dict`).

    What it checks: (1) the certificate, :func:`synth.certify.certify_localization` (the
    file's start pieces propagated through its ``bounces`` action intervals, constant or
    sequenced, every resulting piece at most ``epsilon`` and inside a final piece); (2) the
    simulation: robots start uniformly on the start pieces, bounce ``bounces`` times with
    actions drawn uniformly from each bounce's interval (:func:`synth.simulate.run_schedule`,
    which shares no code with the propagation), and each must end inside one of the final
    pieces. Returns 0 when both pass, 1 otherwise.
    """
    path = args.model
    where = str(path)
    loc = Localization.from_dict(data, where=where)
    env = loc.environment
    if not loc.found:
        raise InvalidQueryError(f"{where}: the localisation has no action interval "
                                f"(status {loc.status}: {loc.reason})")
    ivs = loc.intervals  # one per bounce: constant or sequenced
    eps, n = loc.epsilon, loc.bounces or 0
    start, final = loc.start, loc.final
    tol = env.tolerances.file
    failures = []
    bad_iv = [(lo, hi) for lo, hi in ivs if not 0.0 < lo < hi < math.pi]
    if bad_iv:
        failures.append(f"actions [{bad_iv[0][0]:g}, {bad_iv[0][1]:g}] are not an interval "
                        "inside (0, pi)")
    else:
        failures = certify_localization(data)
    print(f"certificate: {'ok' if not failures else 'FAILED: ' + '; '.join(failures)}")
    what = (f"constant actions [{loc.actions[0]:.4f}, {loc.actions[1]:.4f}] rad" if loc.constant
            else f"sequenced actions ({len(ivs)} intervals)")
    print(f"localisation on {env.name or where}: {what}, "
          f"{n} bounce(s), epsilon {eps:g} {env.units}, {len(final)} final piece(s)")
    robots = args.robots or 10000
    seed = args.seed or 0
    rng = np.random.default_rng([seed, 2])
    lengths = np.array([b - a for _, a, b in start])
    pick = rng.choice(len(start), size=robots, p=lengths / lengths.sum()) if len(start) \
        else np.zeros(0, dtype=int)
    bad = 0
    for k, (e, a, b) in enumerate(start):
        idx = np.flatnonzero(pick == k)
        if not len(idx):
            continue
        pos = rng.uniform(a, b, len(idx))
        if n == 0:
            end_e, end_p, alive = np.full(len(idx), e), pos, np.ones(len(idx), dtype=bool)
        else:
            roll = run_schedule(env, start_edge=e, start_positions=pos, intervals=ivs,
                                seed=seed + k)
            end_e, end_p, alive = roll.edges[:, -1], roll.positions[:, -1], roll.alive
        inside = np.zeros(len(idx), dtype=bool)
        for f, fa, fb in final:
            inside |= (end_e == f) & (end_p >= fa - tol) & (end_p <= fb + tol)
        bad += int((~inside | ~alive).sum())
    print(f"robots {robots}, seed {seed}: inside a final piece after {n} bounces "
          f"{robots - bad}, failures {bad}")
    ok = not failures and bad == 0
    print(f"verdict: {'ok' if ok else 'FAILED'}")
    out = getattr(args, "json", None)
    if out:
        write_json(out, {"kind": "simulation", "plan": where, "plan_kind": "localization",
                         "robots": robots, "seed": int(seed), "failures": bad,
                         "certificate": failures, "certified": not failures, "ok": ok,
                         "units": env.units})
    return 0 if ok else 1
