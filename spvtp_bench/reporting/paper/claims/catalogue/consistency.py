"""The paper against itself (``claims --paper`` only): rows it prints in two tables, its derived columns (the
bootstrap point estimates, prompt-noise's dFDE) and what bold marks in each table."""

from __future__ import annotations

import re
from collections.abc import Sequence

from ...tables import TABLE_LABELS
from ..forms import rel
from ..model import Claim, Kind, Ref
from .vocabulary import (
    BASELINE_INTERVALS,
    BASELINE_RESULTS,
    ENCODER_COLUMNS,
    ENCODER_SCOPES,
    ENCODER_SIZE,
    ENCODER_TYPE,
    EXTERNAL_BASELINES,
    INFORMATION_SOURCES,
    MAIN_COLUMNS,
    NOISE_ROWS,
    OBSERVATION_ENCODER,
    PROMPT_INTERVENTIONS,
    PROMPT_METRICS,
    PROMPT_NOISE,
    VLA_INSTANCE_ID,
)

SECTION = "consistency"
_SAME = "the same values in both places"


def printed_twice(cid: str, text: str, pairs: Sequence[tuple[Ref, Ref]], rescale: dict[str, float] | None = None
                  ) -> Claim:
    """The paper prints the same quantity twice: the second ref's printed values (``printed``) against the
    first's."""
    refs = {f"a{i}": a for i, (a, _) in enumerate(pairs)} | {f"b{i}": b for i, (_, b) in enumerate(pairs)}
    return Claim(cid, pairs[0][0].table, SECTION, text, _SAME, refs,
                 compute=lambda v: [v[f"a{i}"] for i in range(len(pairs))], paper_only=True, kind=Kind.CONSISTENCY,
                 printed=tuple(f"b{i}" for i in range(len(pairs))), rescale=rescale or {})


def _bootstrap_means(other: str) -> Claim:
    """baseline-confidence-intervals' point estimates of BBox + visual minus ``other`` against baseline-results'
    means."""
    refs: dict[str, Ref] = {}
    cols = [("dPos. L2 (cm) [95% CI]", "Pos. L2 (cm)"), ("dFDE (cm) [95% CI]", "FDE (cm)"),
            ("dS@2 (pp) [95% CI]", "S@2 (%)"), ("dS@5 (pp) [95% CI]", "S@5 (%)"), ("dS@10 (pp) [95% CI]", "S@10 (%)")]
    for i, (ci_col, col) in enumerate(cols):
        refs[f"b{i}"] = Ref(BASELINE_INTERVALS, f"vs. {other}", ci_col)
        refs[f"bbv{i}"] = Ref(BASELINE_RESULTS, "BBox + visual", col)
        refs[f"o{i}"] = Ref(BASELINE_RESULTS, other, col)
    return Claim(
        f"cons-bootstrap-vs-{re.sub(r'[^a-z]+', '-', other.lower())}", BASELINE_INTERVALS, SECTION,
        f"the bootstrap point estimates of BBox+Visual minus {other} are the differences of baseline-results' means",
        _SAME, refs, compute=lambda v: [v[f"bbv{i}"] - v[f"o{i}"] for i in range(5)], paper_only=True,
        kind=Kind.CONSISTENCY, printed=tuple(f"b{i}" for i in range(len(cols))))


def _seed42_interventions() -> list[tuple[Ref, Ref]]:
    """prompt-interventions' cells and the same cells of additional-prompt-metrics."""
    c = "Correct BBox + visual"
    pairs = [(Ref(PROMPT_INTERVENTIONS, c, "FDE (cm)"), Ref(PROMPT_METRICS, "BBox + visual", "FDE (cm)")),
             (Ref(PROMPT_INTERVENTIONS, c, "Rot. geo. (deg)"),
              Ref(PROMPT_METRICS, "BBox + visual", "Rot. geo. mean/end (deg)")),
             (Ref(PROMPT_INTERVENTIONS, c, "G-end (%)"), Ref(PROMPT_METRICS, "BBox + visual", "G-end (%)")),
             (Ref(PROMPT_INTERVENTIONS, c, "Combined@10 (%)"), Ref(PROMPT_METRICS, "BBox + visual", "C@5/10 (%)", 1)),
             (Ref(PROMPT_NOISE, "Correct prompt", "Combined@5/10 (%)", 0),
              Ref(PROMPT_METRICS, "BBox + visual", "C@5/10 (%)", 0))]
    for a, b in (("Shuffled object", "Shuffled object"), ("Shuffled target", "Shuffled target"),
                 ("Object/target swap", "Role swap")):
        pairs += [(Ref(PROMPT_INTERVENTIONS, a, "FDE (cm)"), Ref(PROMPT_METRICS, b, "FDE (cm)")),
                  (Ref(PROMPT_INTERVENTIONS, a, "Rot. geo. (deg)"), Ref(PROMPT_METRICS, b, "Rot. geo. mean/end (deg)")),
                  (Ref(PROMPT_INTERVENTIONS, a, "G-end (%)"), Ref(PROMPT_METRICS, b, "G-end (%)")),
                  (Ref(PROMPT_INTERVENTIONS, a, "Combined@10 (%)"), Ref(PROMPT_METRICS, b, "C@5/10 (%)", 1))]
    return pairs


CLAIMS = (
    printed_twice("cons-spot-is-bbv", "external-baselines' SPOT row is baseline-results' BBox + visual row",
                  [(Ref(EXTERNAL_BASELINES, "SPOT", col), Ref(BASELINE_RESULTS, "BBox + visual", col))
                   for col in MAIN_COLUMNS]),
    printed_twice("cons-correct-prompt", "prompt-noise's correct prompt is prompt-interventions' correct row",
                  [(Ref(PROMPT_NOISE, "Correct prompt", "FDE (cm)"),
                    Ref(PROMPT_INTERVENTIONS, "Correct BBox + visual", "FDE (cm)")),
                   (Ref(PROMPT_NOISE, "Correct prompt", "Rot. geo. (deg)"),
                    Ref(PROMPT_INTERVENTIONS, "Correct BBox + visual", "Rot. geo. (deg)")),
                   (Ref(PROMPT_NOISE, "Correct prompt", "Combined@5/10 (%)", 1),
                    Ref(PROMPT_INTERVENTIONS, "Correct BBox + visual", "Combined@10 (%)"))]),
    printed_twice("cons-interventions-seed42", "prompt-interventions' rows are additional-prompt-metrics' "
                  "BBox + visual, shuffled and role-swap rows (both seed 42)", _seed42_interventions()),
    printed_twice("cons-no-prompt-seed42", "information-source-controls' No prompt is additional-prompt-metrics' "
                  "No prompt (both seed 42)",
                  [(Ref(INFORMATION_SOURCES, "No prompt", "FDE (cm)"), Ref(PROMPT_METRICS, "No prompt", "FDE (cm)")),
                   (Ref(INFORMATION_SOURCES, "No prompt", "Grip. L1 (mm)"),
                    Ref(PROMPT_METRICS, "No prompt", "Grip. L1 (mm)"))]),
    printed_twice("cons-vla-category", "vla-instance-id-diagnostic's Category rows are external-baselines' means",
                  [(Ref(VLA_INSTANCE_ID, "Category", col, group=m), Ref(EXTERNAL_BASELINES, m, col))
                   for m in ("SmolVLA", "OpenVLA-OFT", "GR00T N1.6") for col in ("FDE (cm)", "S@10 (%)")]),
    printed_twice("cons-dinov2-default", "observation-encoder-control's DINOv2 (default) is the default SPOT of "
                  "ablation-vision-encoder-type (All; Grip. L1 printed in cm there)",
                  [(Ref(OBSERVATION_ENCODER, "DINOv2 (default)", "Pos. L2 (cm)"),
                    Ref(ENCODER_TYPE, "DINOv2-Base", "Pos. L2 (cm)", group="All")),
                   (Ref(OBSERVATION_ENCODER, "DINOv2 (default)", "FDE (cm)"),
                    Ref(ENCODER_TYPE, "DINOv2-Base", "FDE (cm)", group="All")),
                   (Ref(OBSERVATION_ENCODER, "DINOv2 (default)", "Grip. L1 (cm)"),
                    Ref(ENCODER_TYPE, "DINOv2-Base", "Grip. L1 (mm)", group="All"))],
                  rescale={"a2": 10.0}),  # Grip. L1: cm in observation-encoder-control, mm elsewhere
    printed_twice("cons-dinov2-base-ablations", "ablation-vision-encoder-size's DINOv2-Base rows are "
                  "ablation-vision-encoder-type's",
                  [(Ref(ENCODER_SIZE, "DINOv2-Base", col, group=s), Ref(ENCODER_TYPE, "DINOv2-Base", col, group=s))
                   for s in ENCODER_SCOPES for col in ENCODER_COLUMNS]),
    printed_twice("cons-dinov2-base-is-bbv", "the encoder ablations' DINOv2-Base (All) is additional-prompt-metrics' "
                  "BBox + visual (seed 42)",
                  [(Ref(ENCODER_TYPE, "DINOv2-Base", "FDE (cm)", group="All"),
                    Ref(PROMPT_METRICS, "BBox + visual", "FDE (cm)")),
                   (Ref(ENCODER_TYPE, "DINOv2-Base", "Rot. geo. (deg)", group="All"),
                    Ref(PROMPT_METRICS, "BBox + visual", "Rot. geo. mean/end (deg)")),
                   (Ref(ENCODER_TYPE, "DINOv2-Base", "Grip. L1 (mm)", group="All"),
                    Ref(PROMPT_METRICS, "BBox + visual", "Grip. L1 (mm)"))]),
    *(_bootstrap_means(other) for other in ("No prompt", "Target only", "Visual", "BBox")),
    Claim(
        "cons-noise-delta-column", PROMPT_NOISE, SECTION, "prompt-noise's dFDE column is 100 (FDE / FDE_correct - 1)",
        _SAME, {"c": Ref(PROMPT_NOISE, "Correct prompt", "FDE (cm)"),
                **{f"f{i}": Ref(PROMPT_NOISE, r, "FDE (cm)") for i, r in enumerate(NOISE_ROWS)},
                **{f"d{i}": Ref(PROMPT_NOISE, r, "dFDE (%)") for i, r in enumerate(NOISE_ROWS)}},
        compute=lambda v: [rel(v[f"f{i}"], v["c"]) for i in range(len(NOISE_ROWS))], paper_only=True,
        kind=Kind.CONSISTENCY, printed=tuple(f"d{i}" for i in range(len(NOISE_ROWS)))),
    *(Claim(f"bold-{label}", label, SECTION, f"what bold marks in {label}", "", {}, paper_only=True, kind=Kind.BOLD)
      for label in TABLE_LABELS),
)
