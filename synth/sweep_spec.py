"""Sweep SPECs: the environments a sweep runs over, from a folder, a glob or a generator grid.

A SPEC is a folder or glob of environment files (``models/*.json``), or a generator grid such
as ``star:n=20,40:irregularity=0.1..0.4/4:spikiness=0.1..0.5/5:seeds=0..99`` (values: a list
``a,b``, a range ``lo..hi/count`` or integers ``lo..hi``), ``star:convention=paper:...`` (the
authors' generator, one stream: ``repeats=R:chain=SEED``) or ``rooms:rooms=..:vertices=..``.
:func:`expand_spec` turns it into :class:`SweepItem` s, in a fixed order.

Examples
--------
>>> items = expand_spec("star:n=12:irregularity=0.1..0.3/3:spikiness=0.2:seeds=0..1")
>>> len(items), items[0].label
(6, 'star_n12_i0.1_s0.2_seed0')
"""

from __future__ import annotations

import glob
import math
import random
import re
from dataclasses import dataclass
from pathlib import Path

from synth.environment import Environment
from synth.errors import InvalidQueryError, SynthError
from synth.generate import paper_star, random_star, rooms_and_corridors
from synth.model_files import load_environment

__all__ = ["SweepError", "SweepItem", "expand_spec", "parse_values", "rejected_payload"]


class SweepError(InvalidQueryError):
    """A SPEC, option or scheduler address a sweep cannot use (one line says why)."""



_RANGE = re.compile(r"^(?P<lo>[^.]+(?:\.\d+)?)\.\.(?P<hi>[^/]+)(?:/(?P<k>\d+))?$")


def parse_values(text: str, what: str) -> list:
    """Values of one grid key: ``20,40,80``, ``0..99`` (integers) or ``0.1..0.4/4``.

    ``lo..hi/K`` is K evenly spaced values ``lo + k (hi - lo) / (K - 1)`` (the arithmetic of
    the paper's grid, so 0.1..0.4/5 gives its 0.17500000000000002 bit for bit).

    Examples
    --------
    >>> parse_values("0.1..0.4/4", "irregularity")
    [0.1, 0.2, 0.30000000000000004, 0.4]
    >>> parse_values("0..3", "seeds"), parse_values("20,40", "n")
    ([0, 1, 2, 3], [20, 40])
    """
    out: list = []
    for part in text.split(","):
        part = part.strip()
        m = _RANGE.match(part)
        try:
            if m and m["k"] is not None:
                lo, hi, k = float(m["lo"]), float(m["hi"]), int(m["k"])
                if k < 1:
                    raise ValueError
                out += [lo] if k == 1 else [lo + j * ((hi - lo) / (k - 1)) for j in range(k)]
            elif m:
                lo, hi = int(m["lo"]), int(m["hi"])
                if hi < lo:
                    raise ValueError
                out += list(range(lo, hi + 1))
            else:
                out.append(int(part) if re.fullmatch(r"[+-]?\d+", part) else float(part))
        except ValueError:
            raise SweepError(f"SPEC: {what}={text!r}: {part!r} is not a value, a..b or "
                             "a..b/K") from None
    if not out or any(isinstance(v, float) and not math.isfinite(v) for v in out):
        raise SweepError(f"SPEC: {what}={text!r} gives no finite values")
    return out


@dataclass(frozen=True)
class SweepItem:
    """One environment of a sweep: its position, label and how to get it (JSON-ready).

    ``payload`` holds either the polygon (``outer``, ``holes``) or, for a file that could
    not be read or a draw that was rejected, ``status`` and ``reason``; plus ``meta`` (the
    grid coordinates or the file name).
    """

    index: int
    label: str
    payload: dict


_GRID_KEYS = {
    "star": {"n", "irregularity", "spikiness", "seeds", "convention", "repeats", "chain"},
    "rooms": {"rooms", "vertices", "seeds"},
}


def _grid(spec: str) -> tuple[str, dict[str, str]]:
    kind, _, rest = spec.partition(":")
    keys: dict[str, str] = {}
    for part in filter(None, rest.split(":")):
        name, eq, value = part.partition("=")
        if not eq or not value:
            raise SweepError(f"SPEC {spec!r}: {part!r} is not KEY=VALUES")
        if name not in _GRID_KEYS[kind]:
            raise SweepError(f"SPEC {spec!r}: unknown key {name!r} for {kind} (use "
                             f"{', '.join(sorted(_GRID_KEYS[kind]))})")
        keys[name] = value
    return kind, keys


def _env_payload(env: Environment, meta: dict) -> dict:
    d = env.to_dict()
    return {"outer": d["outer"], "holes": d.get("holes", []), "name": env.name, "meta": meta}


def rejected_payload(status: str, reason: str, meta: dict) -> dict:
    """The payload of an environment that could not be made (its row says why)."""
    return {"status": status, "reason": reason, "meta": meta}


def _expand_star(keys: dict[str, str]) -> list[tuple[str, dict]]:
    conv = keys.get("convention", "synth")
    if conv not in ("synth", "paper"):
        raise SweepError(f"SPEC: convention={conv!r} is not synth or paper")
    ns = parse_values(keys.get("n", "20"), "n")
    irr = parse_values(keys.get("irregularity", "0.5" if conv == "synth" else "0.1"),
                       "irregularity")
    spk = parse_values(keys.get("spikiness", "0.3"), "spikiness")
    if any(not isinstance(n, int) or n < 3 for n in ns):
        raise SweepError(f"SPEC: n={keys.get('n')!r} must be integers >= 3")
    if ("repeats" in keys) != ("chain" in keys) or ("repeats" in keys and "seeds" in keys):
        raise SweepError("SPEC: give seeds=..., or repeats=R with chain=SEED (one stream)")
    out = []
    if "chain" in keys:
        # The paper's experiment: one random stream, polygons drawn repeat by repeat, cell
        # by cell (irregularity rows, spikiness columns), as its experiments.py does.
        if conv != "paper":
            raise SweepError("SPEC: chain= draws the paper's sequence; add convention=paper")
        (chain,), (reps,) = (parse_values(keys["chain"], "chain"),
                             parse_values(keys["repeats"], "repeats"))
        rng = random.Random(int(chain))
        for r in range(int(reps)):
            for i in irr:
                for s in spk:
                    for n in ns:
                        meta = dict(kind="star", convention=conv, n=n, irregularity=i,
                                    spikiness=s, seed=int(chain), repeat=r)
                        label = f"paper_star_n{n}_i{i:g}_s{s:g}_chain{chain}_rep{r}"
                        out.append((label, _star(meta, rng=rng)))
        return out
    seeds = parse_values(keys.get("seeds", "0"), "seeds")
    if any(not isinstance(v, int) or v < 0 for v in seeds):
        raise SweepError("SPEC: seeds must be non-negative integers")
    for n in ns:
        for i in irr:
            for s in spk:
                for seed in seeds:
                    meta = dict(kind="star", convention=conv, n=n, irregularity=i,
                                spikiness=s, seed=seed)
                    pre = "paper_star" if conv == "paper" else "star"
                    out.append((f"{pre}_n{n}_i{i:g}_s{s:g}_seed{seed}", _star(meta)))
    return out


def _star(meta: dict, rng: random.Random | None = None) -> dict:
    try:
        if meta["convention"] == "paper":
            env = (paper_star(meta["n"], irregularity=meta["irregularity"],
                              spikiness=meta["spikiness"], rng=rng) if rng is not None
                   else paper_star(meta["n"], irregularity=meta["irregularity"],
                                   spikiness=meta["spikiness"], seed=meta["seed"]))
        else:
            env = random_star(meta["n"], irregularity=meta["irregularity"],
                              spikiness=meta["spikiness"], seed=meta["seed"])
    except InvalidQueryError as exc:
        raise SweepError(f"SPEC: {exc}") from None
    except SynthError as exc:  # an invalid draw of the paper's generator: counted, not fatal
        return rejected_payload("rejected", str(exc).splitlines()[0], meta)
    return _env_payload(env, meta)


def _expand_rooms(keys: dict[str, str]) -> list[tuple[str, dict]]:
    out = []
    for r in parse_values(keys.get("rooms", "3"), "rooms"):
        for v in parse_values(keys.get("vertices", "8"), "vertices"):
            for seed in parse_values(keys.get("seeds", "0"), "seeds"):
                meta = dict(kind="rooms", rooms=r, vertices=v, seed=seed)
                try:
                    env = rooms_and_corridors(int(r), seed=int(seed), vertices_per_room=int(v))
                except InvalidQueryError as exc:
                    raise SweepError(f"SPEC: {exc}") from None
                out.append((f"rooms_r{r}_v{v}_seed{seed}", _env_payload(env, meta)))
    return out


_ENV_SUFFIXES = (".json", ".geojson", ".wkt")


def _expand_files(spec: str) -> list[tuple[str, dict]]:
    path = Path(spec)
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.is_file() and not p.name.startswith("."))
        if not files:
            raise SweepError(f"SPEC {spec}: the folder is empty")
    elif glob.has_magic(spec):
        files = sorted(Path(p) for p in glob.glob(spec) if Path(p).is_file())
        if not files:
            raise SweepError(f"SPEC {spec}: no file matches")
    elif path.is_file():
        files = [path]
    else:
        raise SweepError(f"SPEC {spec!r} is not a folder, a file, a glob or a generator grid "
                         "(star:KEY=VALUES:..., rooms:KEY=VALUES:...)")
    out = []
    for f in files:
        meta = dict(kind="file", file=f.name)
        try:
            env = load_environment(f)
        except (SynthError, OSError, ValueError) as exc:
            # Not an environment: reported in its own row, and the sweep goes on.
            out.append((f.stem, rejected_payload("error", str(exc).splitlines()[0], meta)))
            continue
        out.append((f.stem, _env_payload(env, meta)))
    return out


def expand_spec(spec: str) -> list[SweepItem]:
    """The environments a SPEC names, in a fixed order.

    Parameters
    ----------
    spec : str
        A folder (every file in it), a glob or a file of environments; or a generator grid
        ``star:KEY=VALUES:...`` (keys ``n``, ``irregularity``, ``spikiness``, ``seeds``,
        ``convention`` = synth | paper, or ``repeats`` with ``chain`` for the paper's single
        random stream) or ``rooms:KEY=VALUES:...`` (``rooms``, ``vertices``, ``seeds``).

    Raises
    ------
    SweepError
        An unparsable SPEC, an empty folder, a glob that matches nothing.

    Examples
    --------
    >>> [i.label for i in expand_spec("star:convention=paper:n=20:irregularity=0.4:"
    ...                               "spikiness=0.5:seeds=0..1")]
    ['paper_star_n20_i0.4_s0.5_seed0', 'paper_star_n20_i0.4_s0.5_seed1']
    >>> expand_spec("star:n=20:irregularity=0.4:spikiness=0.5:seeds=0..1")[1].payload["meta"]
    {'kind': 'star', 'convention': 'synth', 'n': 20, 'irregularity': 0.4, 'spikiness': 0.5, \
'seed': 1}
    """
    spec = str(spec).strip()
    if not spec:
        raise SweepError("SPEC is empty")
    kind = spec.partition(":")[0]
    if kind in _GRID_KEYS and ":" in spec or spec in _GRID_KEYS:
        kind, keys = _grid(spec)
        pairs = _expand_star(keys) if kind == "star" else _expand_rooms(keys)
    else:
        pairs = _expand_files(spec)
    return [SweepItem(k, label, payload) for k, (label, payload) in enumerate(pairs)]
