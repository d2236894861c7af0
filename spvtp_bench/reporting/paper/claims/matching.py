"""Which of the user's results stand for each cell of a claim: ``Matcher`` finds the results of a table row (by
name, else SPOT's by prompt variant) or a figure's role, ``paired_matcher`` keeps a claim's interventions on their
own checkpoint, and ``locate`` reads a ref's value there (``Located``)."""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..results import Results, block_seeds
from ..rows import cell_for, compared_settings, metric_block
from ..tables import PaperTable, load_paper_table
from .model import Claim, Ref


def name_key(text: str) -> str:
    """A results' or a row's name as names are matched: lower case, letters, digits and ``=`` only."""
    return re.sub(r"[^a-z0-9=]+", "", text.lower())


#: source keys that make a row more than "SPOT with this prompt variant and condition"
_SETTINGS = ("inputs", "observation_encoder", "encoder", "history", "instruction")


def is_spot(res: Results) -> bool:
    """Results of SPOT itself: the model its summary records is ``spot`` or ``spot-<variant>`` (the SPOT
    predictor's name)."""
    model = res.model.lower()
    return model == "spot" or model.startswith("spot-")


@dataclass
class Matcher:
    """Finds the results for a table row: a results named after the row (``--results "Visual=DIR"``, also
    ``GROUP/ROW`` and a non-SPOT row's model), else SPOT rows by the prompt variant the results record; in a
    table of models (SPOT against other models), only SPOT's own results (``is_spot``) stand for SPOT's row by
    its variant, so no other model is filed as SPOT. Notes name results by the path given."""

    results: Sequence[Results]
    notes: list[str] = field(default_factory=list)
    #: the results that hold a claim's intervention conditions: its correct-prompt row comes from them too
    #: (see :func:`paired_matcher`)
    paired: Results | None = None

    def for_row(self, table: PaperTable, group: str | None, row: str) -> Results | None:
        _, g, r = table.find(row, group)
        names = {name_key(row)}
        if g.name:
            names.add(name_key(f"{g.name}/{row}"))
        model = r.source.get("model")
        if model and model != "SPOT":
            names.add(name_key(str(model)))
        for res in self.results:
            if name_key(res.name) in names:
                return res
        if model == "SPOT" and "variant" in r.source and not any(k in r.source for k in _SETTINGS):
            hits = [res for res in self.results if res.variant == r.source["variant"] and res.compare is None]
            if "model" in compared_settings(table):  # SPOT against other models: SPOT's own results only
                for res in hits:
                    if not is_spot(res):
                        self.notes.append(f"{res.path}: model {res.model} is not SPOT, so it does not stand for "
                                          f"SPOT's row of {table.label}, a table of models (pass --results "
                                          f"'SPOT={res.path}' to check SPOT's claims there on it all the same)")
                hits = [res for res in hits if is_spot(res)]
            cond = str(r.source.get("condition", "correct"))
            if self.paired is not None and cond in self.paired.conditions \
                    and any(res is self.paired for res in hits):  # the claim's interventions' own folder
                return self.paired
            # stable: those with the row's condition first; in a table of one checkpoint's prompt conditions,
            # the results holding most of them, so every row of a claim comes from one paired folder
            one_checkpoint = compared_settings(table) == ["condition"]
            hits.sort(key=lambda res: (cond not in res.conditions,
                                       -sum(c in res.conditions for c in table.user_conditions) if one_checkpoint
                                       else 0))
            if len(hits) > 1 and cond in hits[1].conditions:
                self.notes.append(f"several results have variant {r.source['variant']}: used {hits[0].path}")
            if hits:
                return hits[0]
        return None

    def for_role(self, role: str) -> Results | None:
        for res in self.results:
            if name_key(res.name) == name_key(role):
                return res
        return None


def paired_matcher(claim: Claim, m: Matcher) -> Matcher:
    """``m`` for one claim: where the claim sets SPOT's prompt interventions (rows of a condition other than the
    correct prompt) against a correct-prompt row, and one results holds every intervention row and the correct
    condition too, that row is taken from those results: an intervention's effect is measured on its own
    checkpoint and seeds, never against the mean of other seeds. Otherwise ``m`` as it is."""
    held: list[Results] = []
    correct_row = False
    for ref in claim.refs.values():
        if ref.table is None:
            continue
        t = load_paper_table(ref.table)
        _, _, r = t.find(ref.row, ref.group)
        if r.source.get("model") != "SPOT":
            continue
        if str(r.source.get("condition", "correct")) == "correct":
            correct_row = True
            continue
        res = m.for_row(t, ref.group, ref.row)
        if res is not None and not any(res is h for h in held):
            held.append(res)
    if correct_row and len(held) == 1 and "correct" in held[0].conditions:
        return Matcher(m.results, m.notes, held[0])
    return m


@dataclass(frozen=True)
class Located:
    """Where a ref's value sits in the user's results: ``seeds`` it averages over, and for a phase or pick/place
    cell its ``group`` (``Approach``, ``Task half pick``) with the samples and (where recorded) episodes of it."""

    results: Results
    table: PaperTable | None
    condition: str
    metric: str
    scope: str
    value: float | None
    std: float | None
    seeds: tuple[Any, ...] = ()
    where: Mapping[str, str] = field(default_factory=dict)
    group: str | None = None
    n_samples: int | None = None
    n_episodes: int | None = None

    @property
    def inputs(self) -> str | None:
        return None if self.table is None else self.table.inputs


def locate(ref: Ref, m: Matcher) -> Located | str:
    """The user's value for ``ref``, or why there is none."""
    if ref.table is None:
        res = m.for_role(ref.row)
        if res is None:
            return f"no results named {ref.row!r} (pass --results '{ref.row}=DIR')"
        return locate_in(ref, res)
    t = load_paper_table(ref.table)
    _, _, r = t.find(ref.row, ref.group, t.part_with_column(ref.column).name)
    res = m.for_row(t, ref.group, ref.row)
    if res is None:
        variant = r.source.get("variant") if not any(k in r.source for k in _SETTINGS) else None
        own = "SPOT's own " if "model" in compared_settings(t) else ""
        how = f" or {own}results of prompt variant {variant}" if variant and r.source.get("model") == "SPOT" else ""
        return f"no results for {ref.table} row {ref.row!r} (pass --results '{ref.row}=DIR'{how})"
    return locate_in(ref, res)


def locate_in(ref: Ref, res: Results) -> Located | str:
    """The value of ``ref`` in ``res`` (the results that stand for its row), or why there is none."""
    if ref.table is None:
        s = res.summary("all")
        correct = None if s is None else s.get("per_condition", {}).get("correct")
        if correct is None:
            return f"{res.name}: no correct condition in {res.path}"
        return Located(res, None, "correct", ref.column, "all", correct["metrics"].get(ref.column),
                       (correct.get("metrics_std") or {}).get(ref.column), block_seeds(correct, res.seeds))
    t = load_paper_table(ref.table)
    part = t.part_with_column(ref.column)
    _, g, r = t.find(ref.row, ref.group, part.name)
    col = part.columns[part.column_index(ref.column)]
    cond = str(r.source.get("condition", "correct"))
    cell, why = cell_for(t, col, g, res, cond)
    if cell is None:
        return why or "missing"
    n = cell[ref.index]
    where = {**t.where, **g.where, **col.where}
    if t.inputs == "compare":
        block: Mapping[str, Any] = {"seeds": list((res.compare or {}).get("seeds") or [])}
    else:
        block = metric_block(t, where, res, cond)[0] or {}
    count = (block.get("metrics") or {}).get("n_samples")
    episodes = block.get("n_episodes")
    return Located(res, t, cond, col.metrics[ref.index], where.get("scope", "all") if t.inputs == "summary" else "",
                   None if n is None else n.value, None if n is None else n.std, block_seeds(block, res.seeds),
                   where, _group_label(t, g.name, where, res),
                   None if count is None else int(count), None if episodes is None else int(episodes))


def _group_label(t: PaperTable, group: str | None, where: Mapping[str, str], res: Results) -> str | None:
    """The phase (``Approach``, ``Pre-grasp (scene2)``) or pick/place stage (``Task half pick``, ``... (high-confidence
    episodes)``) a cell averages over; None for a cell over a whole scope."""
    if t.inputs == "phases":
        phase = where["phase"]
        doc = res.phases or {}
        keys, labels = list(doc.get("phases") or []), list(doc.get("phase_labels") or [])
        label = labels[keys.index(phase)] if phase in keys and len(labels) == len(keys) else phase
        scope = where.get("scope", "all")
        return label if scope == "all" else f"{label} ({scope})"
    if t.inputs == "pick_place":
        label = f"{group or where['split']} {where['stage']}"
        return label + (" (high-confidence episodes)" if where.get("subset") == "high_confidence" else "")
    return None

