"""The rows one ``Results`` contributes to a paper table, built exactly as the table's own rows are built
(``rows_for``; ``cell_for`` one cell of them), and whether a results fits a table at all (``fit_reason``).
"""

from __future__ import annotations

import re
from typing import Any

from .results import Results
from .tables import CONDITION_LABELS, Cell, Column, Group, Num, PaperTable, Part, Row, _latex_escape


def _merged_where(table: PaperTable, group: Group | None, column: Column) -> dict[str, str]:
    return {**table.where, **(group.where if group is not None else {}), **column.where}


def metric_block(table: PaperTable, where: dict[str, str], res: Results, condition: str
                 ) -> tuple[dict[str, Any] | None, str | None]:
    """The ``{"metrics", "metrics_std"}`` block of one condition at ``where``, or None and why not."""
    if table.inputs == "summary":
        scope = where.get("scope", "all")
        s = res.summary(scope)
        if s is None:
            if scope == "all":
                return None, f"{res.name}: no all/summary.json in {res.path}"
            if not res.scenes:
                return None, f"{res.name}: no per-scene summaries in {res.path}"
            return None, (f"{res.name}: no summary for scene {scope.split(':')[1]} in {res.path} (it has "
                          f"{len(res.scenes)} scenes)")
        block = s.get("per_condition", {}).get(condition)
        if block is None:
            return None, f"{res.name}: no {condition} condition in {res.path}"
        return block, None
    if table.inputs == "phases":
        if res.phases is None:
            return None, (f"{res.name}: no phases/summary.json in {res.path} (written by `spvtp-bench score` once "
                          "the phase analysis is part of it)")
        per_cond = res.phases.get("scopes", {}).get(where.get("scope", "all"), {})
        if condition not in per_cond:
            return None, f"{res.name}: no {condition} condition in {res.path}/phases"
        block = per_cond[condition].get(where["phase"])
        return (block, None) if block is not None else (None, f"{res.name}: no phase {where['phase']} in phases")
    if table.inputs == "pick_place":
        if res.pick_place is None:
            return None, (f"{res.name}: no pick_place/summary.json in {res.path} (written by `spvtp-bench score` "
                          "once the pick/place analysis is part of it)")
        subsets = res.pick_place.get("subsets", {})
        per_cond = subsets.get(where.get("subset", "all"), {}).get(where["split"], {})
        if condition not in per_cond:
            return None, f"{res.name}: no {condition} condition in {res.path}/pick_place"
        return per_cond[condition].get(where["stage"]), None
    raise AssertionError(table.inputs)


def cell_for(table: PaperTable, column: Column, group: Group | None, res: Results, condition: str
             ) -> tuple[Cell | None, str | None]:
    """One cell of ``res`` in the layout of ``column`` (the paper's rounding, no bold), or None and why not."""
    where = _merged_where(table, group, column)
    if table.inputs == "compare":
        if res.compare is None:
            return None, f"{res.name}: the bootstrap table needs a `spvtp-bench compare --out` report, not {res.path}"
        nums: list[Num | None] = []
        for m, d in zip(column.metrics, column.decimals):
            r = res.compare["metrics"].get(m)
            if r is None:
                return None, f"{res.name}: no {m} in {res.path}"
            nums.append(Num(r["delta"] * column.scale, d, bool(r["excludes_zero"]), ci_low=r["ci_low"] * column.scale,
                            ci_high=r["ci_high"] * column.scale))
        return tuple(nums), None
    if res.compare is not None:
        return None, f"{res.name}: a compare report fills only the bootstrap table"
    block, why = metric_block(table, where, res, condition)
    if block is None:
        return None, why
    nums = []
    for m, d in zip(column.metrics, column.decimals):
        v = block["metrics"].get(m)
        if column.kind == "change_pct":
            ref_cond = (column.reference or {}).get("condition", "correct")
            if condition == ref_cond:
                nums.append(None)
                continue
            ref, why = metric_block(table, where, res, ref_cond)
            base = None if ref is None else ref["metrics"].get(m)
            if base is None or v is None or base == 0:
                return None, why or f"{res.name}: no {ref_cond} {m} to measure the change against"
            nums.append(Num(100.0 * (v / base - 1.0), d))
            continue
        if v is None:
            nums.append(None)
            continue
        sd = (block.get("metrics_std") or {}).get(m) if column.kind == "mean_std" else None
        nums.append(Num(v * column.scale, d, std=None if sd is None else sd * column.scale))
    return tuple(nums), None


def row_label(table: PaperTable, res: Results, condition: str) -> str:
    """``NAME``, or ``NAME, shuffled object`` where the table's rows are conditions (in a group of its own, the
    condition alone)."""
    cond = CONDITION_LABELS.get(condition, condition)
    if table.user_into == "new_group":
        return cond
    return res.name if condition == "correct" else f"{res.name}, {cond}"


def rows_for(table: PaperTable, part: Part, group: Group | None, res: Results) -> tuple[list[Row], list[str]]:
    """The rows ``res`` contributes to ``part`` (in ``group``): one per condition of the table's row template that
    ``res`` has every cell of; and a note for each row it cannot build."""
    conditions = ["correct"] if table.inputs == "compare" else list(table.user_conditions)
    rows, notes = [], []
    if table.inputs == "compare" and res.compare is not None:
        notes += [f"{res.name}: {w}" for w in res.compare.get("warnings", [])]
    missing: list[str] = []
    for cond in conditions:
        if table.inputs != "compare" and res.compare is None and cond not in res.conditions:
            missing.append(cond)
            continue
        cells, why = [], None
        for c in part.columns:
            cell, why = cell_for(table, c, group, res, cond)
            if cell is None:
                break
            cells.append(cell)
        if why is not None:
            notes.append(why)
            continue
        name = row_label(table, res, cond)
        rows.append(Row(name, _latex_escape(name), {"results": res.name, "condition": cond}, tuple(cells),
                        origin=res.origin if res.origin != "results" else res.name, protocol_id=res.protocol_id))
    if missing and len(missing) < len(conditions):
        notes.append(f"{res.name}: no rows for condition{'s' if len(missing) > 1 else ''} {', '.join(missing)} "
                     f"(not in {res.path})")
    elif missing:
        notes.append(f"{res.name}: none of this table's conditions ({', '.join(missing)}) is in {res.path}")
    return rows, notes


#: source keys a results folder can stand for: what the model is, its prompt variant, its prompt condition
_RECORDED = ("model", "variant", "condition")


def compared_settings(table: PaperTable) -> list[str]:
    """The settings a table's rows differ in (source keys with more than one value; a key some rows lack counts),
    leaving out those that only describe the model of a table of models (external-baselines' ``inputs``)."""
    rows = [r.source for p in table.parts for g in p.groups for r in g.rows]
    keys = sorted({k for src in rows for k in src}, key=lambda k: (k not in _RECORDED, k))
    varied = [k for k in keys if len({repr(src.get(k)) for src in rows}) > 1]
    if "model" not in varied:
        return varied

    def per_model(k: str) -> bool:
        return all(len({repr(src.get(k)) for src in rows if src.get("model") == m}) == 1
                   for m in {src.get("model") for src in rows})

    return [k for k in varied if k in _RECORDED or not per_model(k)]


def _normalized(text: str) -> str:
    return re.sub(r"[^a-z0-9=]+", "", text.lower())


def fit_reason(table: PaperTable, res: Results) -> str | None:
    """Why ``res`` does not belong in ``table`` when tables are chosen for it (``report``, ``tables`` without
    ``--table``), or None when it does.

    It belongs when it is named after one of the table's rows (``DINOv2-Small=DIR``); otherwise when the table
    compares only what a results folder records (models, prompt variants, prompt conditions) or what the row is
    known to stand for (``Results.settings``: the encoder of an encoder-table reference row) and, for a table of
    the prompt conditions of one checkpoint, the results hold one of those conditions besides the correct prompt.
    """
    if table.inputs == "compare" or res.compare is not None:
        return None  # cell_for says why a compare report and a score output do not mix
    names = {_normalized(r.name) for p in table.parts for g in p.groups for r in g.rows}
    names |= {_normalized(f"{g.name}/{r.name}") for p in table.parts for g in p.groups if g.name for r in g.rows}
    if _normalized(res.name) in names:
        return None
    other = [k for k in compared_settings(table) if k not in _RECORDED and k not in res.settings]
    if other:
        return (f"{res.name}: not added: the table compares {', '.join(other)}, which score outputs do not record "
                f"(name the results after one of its rows to add them, or ask for the table with --table)")
    compared = compared_settings(table)
    if compared == ["condition"]:
        wanted = [c for c in table.user_conditions if c != "correct"]
        if not any(c in res.conditions for c in wanted):
            return (f"{res.name}: not added: the table compares prompt conditions ({', '.join(wanted)}) and "
                    f"{res.path} holds none of them")
    return None
