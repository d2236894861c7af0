"""Checking the claims on the user's results (``claims --results``): each claim's cells at the seeds all its rows
share, the hierarchical paired bootstrap interval of each difference it makes (``paired_interval``, the one place
here that pairs seeds and samples), and its verdict."""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ....errors import ConfigError
from ..episodes import EpisodeCounter
from ..results import Results
from .catalogue import select
from .matching import Located, Matcher, locate, locate_in, name_key, paired_matcher
from .model import Claim, DifferenceInterval, Expect, PairedInterval, ResultRow, Verdict

if TYPE_CHECKING:
    import pandas as pd


@lru_cache(maxsize=8)
def _per_sample(path: str) -> pd.DataFrame:
    """A per_sample.parquet's columns the intervals read, a seed not recorded as -1 (read once per file)."""
    import pyarrow.parquet as pq

    from ....metrics.core import VALUE_KEYS

    cols = ["condition", "seed", "sample_id", "episode_key", "scene", *VALUE_KEYS]
    df: pd.DataFrame = pq.read_table(path, columns=cols).to_pandas()
    df["seed"] = df["seed"].fillna(-1).astype("int64")
    return df


def paired_interval(a: Located, b: Located, resamples: int, seed: int) -> PairedInterval | str:
    """The hierarchical paired bootstrap interval of ``a - b`` from the two results' ``per_sample.parquet``, at
    the seeds the two cells average over (``Located.seeds``; all the file holds where they are not given)."""
    from ....scoring import MIN_EPISODES
    from ....stats.bootstrap import paired_bootstrap
    from ....stats.pairing import SeedSet, UnpairedSeeds, UnpairedSeedsError, episode_index, pair

    if not a.scope or not b.scope:
        return "no interval: phase and pick/place cells have no per-sample file to resample"
    if a.results.per_sample is None or b.results.per_sample is None:
        return "no interval: per_sample.parquet missing (point values only)"
    if a.metric != b.metric:
        return "no interval: different metrics"
    frames = []
    for loc in (a, b):
        df = _per_sample(str(loc.results.per_sample))
        df = df[df["condition"] == loc.condition]
        if loc.seeds:  # the claim's common seeds only (a seed not recorded is -1 in the per-sample file)
            df = df[df["seed"].isin([-1 if x is None else int(x) for x in loc.seeds])]
        if loc.scope != "all":
            k = int(loc.scope.split(":")[1])
            scenes = loc.results.scenes
            if k > len(scenes):
                return f"no interval: {loc.results.name} has no scene {k}"
            df = df[df["scene"] == scenes[k - 1]]
        frames.append(df)
    da, db = frames
    scale = 1.0
    if a.table is not None:
        for p in a.table.parts:
            for c in p.columns:
                if a.metric in c.metrics:
                    scale = c.scale
    sides = [SeedSet.of({int(s): (g["sample_id"].to_numpy(str), g[[a.metric]].to_numpy(np.float64) * scale)
                         for s, g in df.groupby("seed")}) for df in (da, db)]
    try:  # the one pairing rule of stats.pairing; the claims refuse unpaired seeds
        paired = pair(sides[0], sides[1], UnpairedSeeds.REFUSE)
    except UnpairedSeedsError:
        return f"no interval: unpaired seeds ({sorted(set(da['seed']))} vs {sorted(set(db['seed']))})"
    if not len(paired.rows):
        return "no interval: no samples in common"
    ids = paired.rows
    seeds = [-1 if x is None else int(x) for x in paired.seeds or ()]  # every seed is an int here
    eps = da.drop_duplicates("sample_id").set_index("sample_id").loc[ids, "episode_key"].astype(str).to_numpy()
    ep_idx = episode_index(eps)
    r = paired_bootstrap(paired.a, paired.b, ep_idx, n_resamples=resamples, seed=seed)
    n_ep = int(ep_idx.max()) + 1
    return {"delta": float(r.point[0]), "ci_low": float(r.lo[0]), "ci_high": float(r.hi[0]), "n_episodes": n_ep,
            "n_samples": len(ids), "seeds": seeds, "few_episodes": n_ep < MIN_EPISODES}


def check_claim_on_results(claim: Claim, m: Matcher, resamples: int = 10_000, seed: int = 0,
                           episodes: EpisodeCounter | None = None) -> ResultRow:
    """The claim's qualitative form on the user's results, at the seeds all its rows share, with bootstrap
    intervals for its differences.

    Every cell is compared at the claim's common seeds: it is the mean over those seeds of the per-seed values
    its results hold (``at_common_seeds``), every interval resamples those seeds only, and the row's ``seeds``
    names them. Verdicts (``Verdict``; ``VERDICT_MEANING`` is the legend):

    - ``inputs missing``: no results for a row the claim needs (or for every row of a claim checked on the rows
      given);
    - ``not enough data``: the rows share no seed, a cell has no samples, fewer than two common seeds for a claim
      on the spread over seeds, a phase or pick/place group of fewer than ``MIN_EPISODES`` validation episodes
      (whatever the form gives), or the form holds but a difference has no interval, or one that includes zero
      or rests on fewer than ``MIN_EPISODES`` episodes;
    - ``not reproduced``: the form fails, or a "no difference" interval excludes zero;
    - ``partly checked``: the form holds, with every interval it has, on the cells the results fill, but they
      fill only N of the claim's M cells;
    - ``reproduced``: the form holds on every cell and every difference has its interval.

    The details name the user's results, never the paper's row they stand for alone: ``mine (as SPOT)``.
    """
    m = paired_matcher(claim, m)
    located, missing = _locate_all(claim, m)
    if missing and (not claim.partial or not located):
        return _result(claim, Verdict.MISSING, detail="; ".join(dict.fromkeys(missing)))
    own = _own_names(claim, located)
    located, seeds, why = at_common_seeds(claim, located)
    if why is not None:
        return _result(claim, Verdict.NOT_ENOUGH, seeds, detail=why)
    values = {k: loc.std if claim.refs[k].stat == "std" else loc.value for k, loc in located.items()}
    if any(claim.refs[k].stat == "std" and values[k] is None for k in located):
        return _result(claim, Verdict.NOT_ENOUGH, seeds, detail="the claim is about the spread over seeds: give "
                       "results with two or more seeds in common")
    counter = episodes if episodes is not None else EpisodeCounter()
    if any(v is None for v in values.values()) and not claim.partial:
        thin = _thin_groups(located, counter)  # an empty phase is one of too few episodes: say which
        return _result(claim, Verdict.NOT_ENOUGH, seeds, detail=_thin_note(thin) if thin else "a cell has no samples")
    ok, detail = claim.evaluate(values)
    shown = {own(claim.refs[k].label()): v for k, v in values.items()}
    notes = [own(detail)] if detail else []
    n_checked = sum(v is not None for v in values.values())
    if n_checked < len(claim.refs):
        notes.append(f"checked on {n_checked} of {len(claim.refs)} cells")
    if ok is None:
        return _result(claim, Verdict.MISSING if missing else Verdict.NOT_ENOUGH, seeds, shown,
                       detail="; ".join(notes + list(dict.fromkeys(missing))))
    thin = _thin_groups(located, counter)
    intervals, flags, iv_notes = _intervals(claim, located, own, resamples, seed)
    verdict, why_notes = _verdict(ok, flags, thin, partly=n_checked < len(claim.refs))
    notes += iv_notes + why_notes
    if verdict == Verdict.PARTLY:
        notes += list(dict.fromkeys(missing))
    return _result(claim, verdict, seeds, shown, intervals, "; ".join(dict.fromkeys(notes)))


def _result(claim: Claim, verdict: Verdict, seeds: Sequence[Any] = (), values: Mapping[str, Any] | None = None,
            intervals: Sequence[DifferenceInterval] = (), detail: str = "") -> ResultRow:
    """One claim's row of ``check_results``."""
    return {"id": claim.id, "table": claim.table, "section": claim.section, "kind": claim.kind, "text": claim.text,
            "form": claim.form, "verdict": verdict, "seeds": list(seeds), "values": dict(values or {}),
            "intervals": [cast(DifferenceInterval, dict(iv)) for iv in intervals], "detail": detail}


def _locate_all(claim: Claim, m: Matcher) -> tuple[dict[str, Located], list[str]]:
    """The claim's cells in the results (ref name -> where), and why each of the others has none."""
    located: dict[str, Located] = {}
    missing: list[str] = []
    for k, ref in claim.refs.items():
        loc = locate(ref, m)
        if isinstance(loc, str):
            missing.append(loc)
        else:
            located[k] = loc
    return located, missing


def _seed_key(s: Any) -> tuple[bool, str, int]:
    return (s is None, "" if s is None or isinstance(s, int) else str(s), s if isinstance(s, int) else 0)


def seeds_text(seeds: Sequence[Any]) -> str:
    """``seeds 0, 1, 42`` (a seed not recorded: ``unrecorded``); ``no seeds recorded`` for none."""
    if not seeds:
        return "no seeds recorded"
    return "seeds " + ", ".join("unrecorded" if s is None else str(s) for s in sorted(seeds, key=_seed_key))


def at_common_seeds(claim: Claim, located: Mapping[str, Located]
                    ) -> tuple[dict[str, Located], tuple[Any, ...], str | None]:
    """The cells at the seeds all of them have: each cell whose results hold other seeds too is read again from
    those results reduced to the common seeds (``Results.at_seeds``: the mean of its per-seed values over them).

    Returns the cells, the common seeds (sorted) and, where they cannot be compared, why: no seed in common
    (naming each results' seeds), or results without per-seed values for a cell that needs reducing. A cell
    whose results record no seeds is taken as it is."""
    known = {k: set(loc.seeds) for k, loc in located.items() if loc.seeds}
    if not known:
        return dict(located), (), None
    common = set.intersection(*known.values())
    if not common:
        have = dict.fromkeys(f"{_stands_for(claim, located, loc.results)} has {seeds_text(loc.seeds)}"
                             for k, loc in located.items() if k in known)
        return dict(located), (), "no seed in common: " + "; ".join(have)
    seeds = tuple(sorted(common, key=_seed_key))
    out: dict[str, Located] = {}
    reduced: dict[int, Results] = {}
    for k, loc in located.items():
        if k not in known or known[k] == common:
            out[k] = loc
            continue
        if id(loc.results) not in reduced:
            reduced[id(loc.results)] = loc.results.at_seeds(seeds)
        again = locate_in(claim.refs[k], reduced[id(loc.results)])
        if isinstance(again, str) or set(again.seeds) != common:
            return dict(located), seeds, (f"{loc.results.name}: {loc.results.path} holds no per-seed values to "
                                          f"compare at {seeds_text(seeds)}, the seeds the claim's rows share")
        out[k] = again
    return out, seeds, None


def _stands_for(claim: Claim, located: Mapping[str, Located], res: Results) -> str:
    """``NAME (as ROW, ROW)``: a results and the rows of the claim it stands for under another name."""
    rows = dict.fromkeys(claim.refs[k].row for k, loc in located.items() if loc.results is res
                         and claim.refs[k].table is not None and name_key(res.name) != name_key(claim.refs[k].row))
    return res.name + (f" (as {', '.join(rows)})" if rows else "")


def _thin_groups(located: Mapping[str, Located], counter: EpisodeCounter) -> list[str]:
    """The phase and pick/place groups of the claim's cells with fewer than ``MIN_EPISODES`` validation
    episodes, each as ``Approach: 1 episode``."""
    from ....scoring import MIN_EPISODES

    thin: dict[str, None] = {}
    for loc in located.values():
        size = counter.size(loc)
        if size is not None and size.too_few(MIN_EPISODES):
            thin.setdefault(size.text(), None)
    return list(thin)


@dataclass
class _Flags:
    """What the intervals of a claim's differences say, together."""

    inconclusive: bool = False  # a directed difference whose interval does not exclude zero on its side
    contradicted: bool = False  # a "no difference" whose interval excludes zero
    few: bool = False  # an interval over fewer than MIN_EPISODES episodes
    no_interval: bool = False  # a difference without an interval


def _intervals(claim: Claim, located: Mapping[str, Located], own: Callable[[str], str], resamples: int,
               seed: int) -> tuple[list[DifferenceInterval], _Flags, list[str]]:
    """The paired interval of every difference the claim makes between cells it has; with the flags and notes."""
    from ....scoring import MIN_EPISODES

    intervals: list[DifferenceInterval] = []
    flags, notes = _Flags(), []
    for d in claim.diffs:
        if d.a not in located or d.b not in located:
            continue
        iv = paired_interval(located[d.a], located[d.b], resamples, seed)
        label = own(f"{claim.refs[d.a].label()} minus {claim.refs[d.b].label()}")
        if isinstance(iv, str):
            intervals.append({"difference": label, "expect": d.expect, "note": iv})
            flags.no_interval = True
            continue
        lo, hi = iv["ci_low"], iv["ci_high"]
        if d.expect == Expect.SAME:
            flags.contradicted |= lo > 0 or hi < 0
        else:
            flags.inconclusive |= not (hi < 0 if d.expect == Expect.LOWER else lo > 0)
        if iv["few_episodes"]:
            flags.few = True
            notes.append(f"intervals over {iv['n_episodes']} validation episodes (fewer than {MIN_EPISODES}) are "
                         "not trustworthy")
        intervals.append({"difference": label, "expect": d.expect, **iv})
    return intervals, flags, notes


def _thin_note(thin: Sequence[str]) -> str:
    from ....scoring import MIN_EPISODES

    return (f"too few validation episodes in a phase or pick/place group ({'; '.join(thin)}; a group needs "
            f"{MIN_EPISODES})")


def _verdict(ok: bool, flags: _Flags, thin: Sequence[str], partly: bool) -> tuple[Verdict, list[str]]:
    """The verdict of a claim whose form was evaluated (``ok``), and the notes that say why."""
    if thin:
        return Verdict.NOT_ENOUGH, [_thin_note(thin)]
    if not ok or (flags.contradicted and not flags.few):
        return Verdict.NOT_REPRODUCED, []
    if flags.inconclusive or flags.few or flags.no_interval:
        notes = []
        if flags.inconclusive:
            notes.append("the direction holds but an interval includes zero")
        if flags.no_interval:
            notes.append("the direction holds but a difference has no interval, and reproduced needs every "
                         "interval")
        return Verdict.NOT_ENOUGH, notes
    return (Verdict.PARTLY if partly else Verdict.REPRODUCED), []


def _own_names(claim: Claim, located: Mapping[str, Located]) -> Callable[[str], str]:
    """A rewriter of detail text: each paper row name a results folder stands for becomes ``NAME (as ROW)``, so no
    detail calls the user's model by the paper's model (``SPOT``) or prompt rows' names."""
    swap: dict[str, str] = {}
    for k, loc in located.items():
        row = claim.refs[k].row
        if claim.refs[k].table is not None and name_key(loc.results.name) != name_key(row):
            swap.setdefault(row, f"{loc.results.name} (as {row})")
    if not swap:
        return lambda text: text
    for ref in claim.refs.values():  # every row name matches as a whole, so "BBox" never bites "BBox + visual"
        if ref.table is not None:
            swap.setdefault(ref.row, ref.row)
    pattern = re.compile(r"(?<![\w])(" + "|".join(re.escape(r) for r in sorted(swap, key=len, reverse=True)) +
                         r")(?![\w])")
    return lambda text: pattern.sub(lambda m: swap[m[1]], text)


def check_results(results: Sequence[Results], ids: Sequence[str] | None = None, resamples: int = 10_000,
                  seed: int = 0, allow_mixed_protocols: bool = False, gt_dir: str | Path | None = None,
                  ) -> tuple[list[ResultRow], list[str]]:
    """Every sentence claim (not the paper's own consistency checks) on the results; returns rows and notes.

    ``gt_dir``: the ground-truth bundle the phase claims count each phase's episodes on where the results' phase
    summaries do not record them (None: the bundle registered for their protocol, if any; ``EpisodeCounter``).
    """
    from ....scoring import check_bootstrap_options

    check_bootstrap_options(resamples, seed)
    pids = {r.protocol_id for r in results if r.protocol_id}
    if len(pids) > 1 and not allow_mixed_protocols:
        raise ConfigError("results come from different protocols (" + ", ".join(sorted(p[:12] for p in pids)) + ")",
                          fix="score every model on one protocol, or pass --mix-protocols if you mean to mix them")
    m = Matcher(results)
    counter = EpisodeCounter(gt_dir)
    rows = [check_claim_on_results(c, m, resamples, seed, counter) for c in select(ids) if not c.paper_only]
    return rows, list(dict.fromkeys(m.notes + counter.notes))


def applicable(rows: Sequence[ResultRow]) -> list[ResultRow]:
    """The rows of the claims the results can check: every verdict but ``inputs missing``."""
    return [r for r in rows if r["verdict"] != Verdict.MISSING]

