"""The paper's quantitative sentences as checkable statements, each tied to the table cells it is computed from.

A ``Claim`` names its cells (``Ref``: table, row, column), the numbers its sentence states, how to recompute
them from the cells (``compute``) and its qualitative form (``holds``: a direction, an ordering, "the best",
"most of the gain"). Two checks use it:

- ``check_paper`` recomputes every claim from the paper's own table data and reports the stated value, the
  recomputed one and whether they agree at the printed precision (or only within the rounding of the cells the
  sentence is computed from), so an inconsistency in the paper is a row, not silence. It also checks the paper's
  tables against each other (rows printed twice, the derived columns, what bold marks).
- ``check_results`` evaluates each claim's qualitative form on the user's results (score outputs found for the
  table rows by name, or by prompt variant), at the seeds all the claim's rows share (each cell the mean of its
  per-seed values over them), with the hierarchical paired bootstrap interval where the claim is a difference,
  and says reproduced / partly checked / not reproduced / not enough data / inputs missing (``Verdict``) and on
  which seeds.

Claims on the architecture ablations are stated on figures, whose numbers are not in the paper: ``check_paper``
lists them without a recomputed value, ``check_results`` checks them on results named after the figure's roles
(``diffusion``, ``flow``, ``K=0`` ... ``K=12``, ``frozen``, ``fine-tuned``).

The package, the catalogue (data) apart from the engine that checks it:

- ``model``: the records (``Ref``, ``Stated``, ``Diff``, ``Claim``), their enums (``Kind``, ``Expect``,
  ``Agreement``, ``Verdict``) and the rows the checks give (``PaperRow``, ``ResultRow``);
- ``forms``: the pieces claims are written with (``key``, ``grid``, ``stated``) and the predicates of their forms
  (``best``, ``strictly``, ``every`` ...);
- ``catalogue/``: the claims, one module per section of the paper (``claims``, ``select``);
- ``on_paper``: checking them on the paper's numbers (``check_paper``);
- ``matching``: which of the user's results stand for each cell (``Matcher``, ``locate``);
- ``on_results``: checking them on the user's results, with the paired intervals (``check_results``);
- ``render``: the reports (``paper_report``, ``results_report``, ``render_results``);
- ``output``: the file ``claims --out`` writes (``check_claims_output``).

Every name below is importable from here.
"""

from __future__ import annotations

from ..tables import load_paper_table
from .catalogue import CLAIMS, claims, select
from .catalogue.dataset import DATASET, DATASET_SOURCE
from .catalogue.figures import FIGURE_ROLES
from .forms import SIMILAR, best, best_checks, every, grid, key, lower_than, rel, stated, strictly
from .matching import Located, Matcher, is_spot, locate, locate_in, paired_matcher
from .model import (
    VERDICT_MEANING,
    Agreement,
    Claim,
    Compute,
    Diff,
    DifferenceInterval,
    Expect,
    Holds,
    Kind,
    PairedInterval,
    PaperRow,
    Ref,
    ResultRow,
    Stated,
    Values,
    Verdict,
)
from .on_paper import check_claim_on_paper, check_paper, paper_value, stated_values
from .on_results import (
    _per_sample,
    applicable,
    at_common_seeds,
    check_claim_on_results,
    check_results,
    paired_interval,
    seeds_text,
)
from .output import check_claims_output, is_claims_output
from .render import paper_report, render_results, results_report, verdict_counts, verdict_legend

REPRODUCED, PARTLY, NOT_REPRODUCED = Verdict.REPRODUCED, Verdict.PARTLY, Verdict.NOT_REPRODUCED
NOT_ENOUGH, MISSING = Verdict.NOT_ENOUGH, Verdict.MISSING
AGREES, WITHIN_ROUNDING, DISAGREES = Agreement.AGREES, Agreement.WITHIN_ROUNDING, Agreement.DISAGREES
NO_TABLE, QUALITATIVE = Agreement.NO_TABLE, Agreement.QUALITATIVE

__all__ = [
    "AGREES", "CLAIMS", "DATASET", "DATASET_SOURCE", "DISAGREES", "FIGURE_ROLES", "MISSING", "NOT_ENOUGH",
    "NOT_REPRODUCED", "NO_TABLE", "PARTLY", "QUALITATIVE", "REPRODUCED", "SIMILAR", "VERDICT_MEANING",
    "WITHIN_ROUNDING", "Agreement", "Claim", "Compute", "DifferenceInterval", "Diff", "Expect", "Holds", "Kind",
    "Located", "Matcher", "PairedInterval", "PaperRow", "Ref", "ResultRow", "Stated", "Values", "Verdict",
    "_per_sample", "applicable", "at_common_seeds", "best", "best_checks", "check_claim_on_paper",
    "check_claim_on_results", "check_claims_output", "check_paper", "check_results", "claims", "every", "grid",
    "is_claims_output", "is_spot", "key", "load_paper_table", "locate", "locate_in", "lower_than", "paired_interval",
    "paired_matcher", "paper_report", "paper_value", "rel", "render_results", "results_report", "seeds_text",
    "select", "stated", "stated_values", "strictly", "verdict_counts", "verdict_legend",
]
