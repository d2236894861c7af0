"""How far a retrained reference run is from the committed one (``spot reference --verify``, ``lerobot reference
--verify``): bit-identical, within the committed runs' seed spread, or outside it.

A run is retrained from its ``commands.md`` in a scratch folder (the callers do that); this module compares the
new run with the committed record and predictions file:

- the training: the loss at every step both records logged (largest absolute difference) and the validation FDE
  per epoch;
- every scored metric of the two prediction files, and a paired bootstrap of new minus committed over validation
  episodes (``scoring.compare``);
- the seed spread: the paired bootstrap of two committed seeds of the run's variant (each pair of committed
  seeds, their seed labels set equal so that they pair sample by sample), the yardstick of "my machine" against
  "a bug".

The verdict: ``bit-identical`` when the new predictions' rows and actions equal the committed file's byte for
byte; ``within the seed spread`` when, for every headline metric, the new-minus-committed difference is no larger
than the largest bound of the 95% intervals that two committed seeds give; ``outside the seed spread`` otherwise;
``no seed spread`` when the committed folder holds one seed only (nothing to judge by, unless bit-identical).
Nothing here imports torch.
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from ..io import atomic_write_json

#: the metrics a verdict checks (the README's columns)
HEADLINE = ("pos_l2_cm", "fde_cm", "rot_geo_deg", "grip_l1_mm", "s2_pct", "s5_pct", "s10_pct", "combined10_pct")
#: the verdicts that exit 0
PASSING = ("bit-identical", "within the seed spread")


def identical_predictions(a: Path, b: Path) -> bool:
    """Whether two predictions files hold the same rows (ids, seeds, conditions) and the same actions' bytes;
    their metadata (machine paths in the predictor options) may differ."""
    import pyarrow.parquet as pq

    ta, tb = pq.read_table(a), pq.read_table(b)
    if ta.num_rows != tb.num_rows or set(ta.column_names) != set(tb.column_names):
        return False
    return all(ta.column(c).combine_chunks().equals(tb.column(c).combine_chunks()) for c in ta.column_names)


def _losses(record: dict[str, Any]) -> dict[int, float]:
    rows = record.get("losses") or record.get("logged_losses") or []
    return {int(r["step"]): float(r["loss"]) for r in rows if isinstance(r, dict) and r.get("loss") is not None}


def training_difference(committed: dict[str, Any], new: dict[str, Any]) -> dict[str, Any]:
    """The loss curve's largest absolute difference over the steps both records logged (the final loss where a
    record has no curve), and the validation FDE of each epoch both validated."""
    a, b = _losses(committed), _losses(new)
    steps = sorted(set(a) & set(b))
    out: dict[str, Any] = {}
    if steps:
        worst = max(steps, key=lambda s: abs(a[s] - b[s]))
        out["loss"] = {"steps_compared": len(steps), "max_abs_difference": abs(a[worst] - b[worst]),
                       "at_step": worst, "committed": a[worst], "new": b[worst]}
    else:
        fa = committed.get("final_loss", committed.get("final_logged_loss"))
        fb = new.get("final_loss", new.get("final_logged_loss"))
        out["loss"] = {"steps_compared": 0, "final_committed": fa, "final_new": fb,
                       "max_abs_difference": abs(fa - fb) if fa is not None and fb is not None else None}
    va = {int(r["epoch"]): r["fde_cm"] for r in committed.get("validation") or []}
    vb = {int(r["epoch"]): r["fde_cm"] for r in new.get("validation") or []}
    out["validation_fde_cm"] = [{"epoch": e, "committed": va[e], "new": vb[e], "difference": vb[e] - va[e]}
                                for e in sorted(set(va) & set(vb))]
    return out


def _relabelled(src: Path, seed: int, dest: Path) -> Path:
    """A copy of a predictions file with every row's seed set to ``seed`` (two seeds' files then pair)."""
    import numpy as np
    import pyarrow as pa
    import pyarrow.parquet as pq

    from ..io import atomic_path

    t = pq.read_table(src)
    col = pa.array(np.full(t.num_rows, seed, np.int64), pa.int64())
    t = t.set_column(t.column_names.index("seed"), "seed", col) if "seed" in t.column_names \
        else t.append_column("seed", col)
    dest.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(dest, suffix=".parquet") as tmp:
        pq.write_table(t, tmp)
    return dest


def _bootstrap(a: Path, b: Path, gt: Path, resamples: int, allow_few_episodes: bool) -> dict[str, Any]:
    from ..scoring import compare

    res = compare(a, b, gt, resamples=resamples, seed=0, allow_few_episodes=allow_few_episodes)
    return {k: {x: res["metrics"][k][x] for x in ("delta", "ci_low", "ci_high")} for k in HEADLINE}


def seed_spread(files: dict[int, Path], gt: Path, scratch: Path, resamples: int,
                allow_few_episodes: bool) -> dict[str, Any] | None:
    """The paired bootstrap of each pair of committed seeds (``files`` by seed) and, per headline metric, the
    largest bound of their 95% intervals (``bound``): how far two seeds of one configuration land apart."""
    if len(files) < 2:
        return None
    pairs: list[dict[str, Any]] = []
    for i, j in itertools.combinations(sorted(files), 2):
        a = _relabelled(files[i], 0, scratch / "spread" / f"seed{i}.parquet")
        b = _relabelled(files[j], 0, scratch / "spread" / f"seed{j}.parquet")
        pairs.append({"seeds": [i, j], "metrics": _bootstrap(a, b, gt, resamples, allow_few_episodes)})
    bound = {k: max(max(abs(p["metrics"][k]["ci_low"]), abs(p["metrics"][k]["ci_high"])) for p in pairs)
             for k in HEADLINE}
    return {"seeds": sorted(files), "pairs": pairs, "bound": bound}


def verify(new_pred: Path, committed_pred: Path, new_record: dict[str, Any], committed_record: dict[str, Any],
           spread_files: dict[int, Path], gt: Path, scratch: Path, resamples: int = 2000,
           allow_few_episodes: bool = False, what: str = "") -> dict[str, Any]:
    """The report of one retrained run against its committed record (see the module docstring)."""
    from ..scoring import score

    identical = identical_predictions(new_pred, committed_pred)
    metrics = {}
    new_m = score([new_pred], gt)["all"]["metrics"]
    old_m = score([committed_pred], gt)["all"]["metrics"]
    for k in HEADLINE:
        metrics[k] = {"committed": old_m[k], "new": new_m[k], "difference": new_m[k] - old_m[k]}
    paired = None if identical else _bootstrap(new_pred, committed_pred, gt, resamples, allow_few_episodes)
    spread = seed_spread(spread_files, gt, scratch, resamples, allow_few_episodes)
    outside = []
    if identical:
        verdict = "bit-identical"
    elif spread is None:
        verdict = "no seed spread"
    else:
        outside = [k for k in HEADLINE if abs(metrics[k]["difference"]) > spread["bound"][k]]
        verdict = "outside the seed spread" if outside else "within the seed spread"
    return {"run": what, "verdict": verdict, "bit_identical": identical, "outside": outside,
            "training": training_difference(committed_record, new_record), "metrics": metrics,
            "paired_bootstrap_new_minus_committed": paired, "seed_spread": spread,
            "conditions": {"committed": committed_record.get("conditions"), "new": new_record.get("conditions")}}


def _num(x: Any, d: int = 4) -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{d}f}"


def verify_text(report: dict[str, Any]) -> str:
    """The report as the terminal shows it."""
    lines = [f"verify {report['run']}: {report['verdict']}"]
    loss = report["training"]["loss"]
    if loss.get("steps_compared"):
        lines.append(f"  loss curve: largest difference {loss['max_abs_difference']:.3g} at step {loss['at_step']} "
                     f"over {loss['steps_compared']} logged steps")
    else:
        lines.append(f"  final loss: committed {_num(loss.get('final_committed'), 5)}, "
                     f"new {_num(loss.get('final_new'), 5)} (the committed record logs no curve)")
    for v in report["training"]["validation_fde_cm"]:
        lines.append(f"  validation FDE epoch {v['epoch']}: committed {v['committed']:.3f} cm, new {v['new']:.3f} cm "
                     f"({v['difference']:+.3f})")
    spread = report["seed_spread"]
    paired = report["paired_bootstrap_new_minus_committed"]
    lines.append(f"  {'metric':<16}{'committed':>11}{'new':>11}{'new - c.':>10}"
                 + (f"{'95% CI':>20}" if paired else "") + (f"{'seed bound':>12}" if spread else ""))
    for k, m in report["metrics"].items():
        row = f"  {k:<16}{m['committed']:>11.4f}{m['new']:>11.4f}{m['difference']:>+10.4f}"
        if paired:
            row += f"{'[' + _num(paired[k]['ci_low']) + ', ' + _num(paired[k]['ci_high']) + ']':>20}"
        if spread:
            row += f"{spread['bound'][k]:>12.4f}"
        lines.append(row + ("  <- outside" if k in report["outside"] else ""))
    if spread:
        lines.append(f"  seed bound: the largest bound of the 95% intervals of committed seeds "
                     f"{', '.join(map(str, spread['seeds']))} paired with each other")
    else:
        lines.append("  no seed spread: the committed folder holds one seed of this variant and of every other")
    c = report["conditions"]
    if c["committed"] and c["new"]:
        from ..provenance import differences

        diff = differences(c["committed"], c["new"])
        lines.append("  conditions: " + ("the same as the committed run's" if not diff else "differ: " + "; ".join(diff)))
    elif not c["committed"]:
        lines.append("  conditions: the committed record names none (made before 0.3.0)")
    return "\n".join(lines)


def spread_files(folder: Path, variant: str) -> tuple[str, dict[int, Path]]:
    """The committed prediction files to measure the seed spread with: ``variant``'s seeds, or, where it has
    one, those of the variant with the most seeds (named in the first value)."""
    def seeds_of(v: str) -> dict[int, Path]:
        out = {}
        for f in sorted((folder / "predictions" / v).glob("seed*.parquet")):
            try:
                out[int(f.stem.removeprefix("seed"))] = f
            except ValueError:
                continue
        return out

    own = seeds_of(variant)
    if len(own) >= 2:
        return variant, own
    others = sorted((d.name for d in (folder / "predictions").iterdir() if d.is_dir()),
                    key=lambda v: (-len(seeds_of(v)), v)) if (folder / "predictions").is_dir() else []
    if others and len(seeds_of(others[0])) >= 2:
        return others[0], seeds_of(others[0])
    return variant, own


def committed_record(folder: Path, key: str, value: str, seed: int) -> dict[str, Any]:
    """The committed ``runs.json`` record whose ``key`` is ``value`` at ``seed``."""
    f = folder / "runs.json"
    try:
        doc = json.loads(f.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ConfigError(f"no committed runs to verify against ({exc.__class__.__name__})", where=str(f),
                          fix="pass --reference-root naming a reference folder with runs.json") from None
    for r in doc.get("runs") or []:
        if isinstance(r, dict) and r.get(key) == value and r.get("seed") == seed:
            return r
    have = sorted(f"{r.get(key)}:{r.get('seed')}" for r in doc.get("runs") or [] if isinstance(r, dict))
    raise ConfigError(f"the committed folder holds no run {value}:{seed}", where=str(f),
                      fix=f"verify one of {', '.join(have[:12]) or 'none'}")


def write_report(report: dict[str, Any], path: Path) -> Path:
    atomic_write_json(path, report)
    return path


def passed(report: dict[str, Any]) -> bool:
    return report["verdict"] in PASSING


__all__: Sequence[str] = ("verify", "verify_text", "seed_spread", "spread_files", "committed_record",
                          "identical_predictions", "training_difference", "write_report", "passed", "HEADLINE")
