"""Prompting Baselines: SPOT under each prompt variant (``baseline-results``), with the abstract's and the
conclusion's sentences on the same table."""

from __future__ import annotations

from ..forms import best, every, grid, key, lower_than, stated
from ..model import Claim, Diff, Expect, Ref, Values
from .vocabulary import BASELINE_RESULTS, LOWER_IS_BETTER, MAIN_COLUMNS, PROMPT_ROWS

SECTION = "Prompting Baselines"
#: the prompts besides No prompt
_SPATIAL_PROMPTS = ("Target only", "Visual", "BBox", "BBox + visual")
#: where the full prompt improves on Target only, and in which direction
_FURTHER = [("Pos. L2 (cm)", Expect.LOWER), ("S@5 (%)", Expect.HIGHER), ("S@10 (%)", Expect.HIGHER)]

_all = grid(BASELINE_RESULTS, PROMPT_ROWS, MAIN_COLUMNS)


def _some(*keys: str) -> dict[str, Ref]:
    return {k: _all[k] for k in keys}


def _best_in(v: Values, subject: str) -> list[str]:
    """The columns where ``subject`` is the best prompt."""
    return [col for col in MAIN_COLUMNS if best(v, key(subject, col), [key(r, col) for r in PROMPT_ROWS],
                                                "lower" if col in LOWER_IS_BETTER else "higher")]


def _worse(v: Values, a: str, b: str, col: str) -> bool:
    return (v[key(a, col)] > v[key(b, col)]) if col in LOWER_IS_BETTER else (v[key(a, col)] < v[key(b, col)])


CLAIMS = (
    Claim(
        "pb-bbv-lowers-pos-fde", BASELINE_RESULTS, SECTION,
        "Compared with No Prompt, BBox+Visual lowers Pos. L2 and FDE by 2.49 cm and 6.61 cm, respectively",
        "BBox + visual has lower Pos. L2 and FDE than No prompt",
        _some(key("No prompt", "Pos. L2 (cm)"), key("BBox + visual", "Pos. L2 (cm)"), key("No prompt", "FDE (cm)"),
              key("BBox + visual", "FDE (cm)")),
        stated("2.49", "6.61", unit=" cm"),
        compute=lambda v: [v["No prompt|Pos. L2 (cm)"] - v["BBox + visual|Pos. L2 (cm)"],
                           v["No prompt|FDE (cm)"] - v["BBox + visual|FDE (cm)"]],
        holds=lambda v: (v["BBox + visual|Pos. L2 (cm)"] < v["No prompt|Pos. L2 (cm)"]
                         and v["BBox + visual|FDE (cm)"] < v["No prompt|FDE (cm)"]),
        diffs=(Diff("BBox + visual|Pos. L2 (cm)", "No prompt|Pos. L2 (cm)", Expect.LOWER),
               Diff("BBox + visual|FDE (cm)", "No prompt|FDE (cm)", Expect.LOWER))),
    Claim(
        "pb-bbv-improves-s10", BASELINE_RESULTS, SECTION, "and improves S@10 by 13.95%",
        "BBox + visual has a higher S@10 than No prompt",
        _some(key("No prompt", "S@10 (%)"), key("BBox + visual", "S@10 (%)")), stated("13.95", unit=" pp"),
        compute=lambda v: [v["BBox + visual|S@10 (%)"] - v["No prompt|S@10 (%)"]],
        holds=lambda v: v["BBox + visual|S@10 (%)"] > v["No prompt|S@10 (%)"],
        diffs=(Diff("BBox + visual|S@10 (%)", "No prompt|S@10 (%)", Expect.HIGHER),)),
    Claim(
        "pb-s2-unchanged", BASELINE_RESULTS, SECTION, "while leaving S@2 largely unchanged",
        "BBox + visual's S@2 is within 1 pp of No prompt's (and the interval includes zero)",
        _some(key("No prompt", "S@2 (%)"), key("BBox + visual", "S@2 (%)")),
        holds=lambda v: abs(v["BBox + visual|S@2 (%)"] - v["No prompt|S@2 (%)"]) < 1.0,
        diffs=(Diff("BBox + visual|S@2 (%)", "No prompt|S@2 (%)", Expect.SAME),)),
    Claim(
        "pb-visual-best-several", BASELINE_RESULTS, SECTION,
        "Visual Prompt achieves the best performance on several mean metrics",
        "Visual is the best prompt in at least two of the seven metrics", _all,
        holds=lambda v: (len(_best_in(v, "Visual")) >= 2, "best in: " + (", ".join(_best_in(v, "Visual")) or "none"))),
    Claim(
        "pb-bbox-weaker", BASELINE_RESULTS, SECTION, "whereas BBox alone is generally weaker",
        "BBox is worse than Visual and than BBox + visual in at least four of the seven metrics", _all,
        holds=lambda v: every([(sum(_worse(v, "BBox", o, col) for col in MAIN_COLUMNS) >= 4,
                                f"BBox is not worse than {o} in most metrics") for o in ("Visual", "BBox + visual")])),
    Claim(
        "pb-bbv-highest-s10", BASELINE_RESULTS, SECTION, "BBox+Visual achieves the highest S@10",
        "BBox + visual has the highest S@10", grid(BASELINE_RESULTS, PROMPT_ROWS, ("S@10 (%)",)),
        holds=lambda v: best(v, key("BBox + visual", "S@10 (%)"), [key(r, "S@10 (%)") for r in PROMPT_ROWS], "higher"),
        partial=True),
    Claim(
        "pb-bbv-stabler", BASELINE_RESULTS, SECTION,
        "and reduces the across-seed standard deviation from 3.17% to 0.41% relative to Visual Prompt",
        "BBox + visual's S@10 standard deviation over seeds is below Visual's",
        {"visual": Ref(BASELINE_RESULTS, "Visual", "S@10 (%)", stat="std"),
         "bbv": Ref(BASELINE_RESULTS, "BBox + visual", "S@10 (%)", stat="std")},
        stated("3.17", "0.41", unit=" pp"), compute=lambda v: [v["visual"], v["bbv"]],
        holds=lambda v: v["bbv"] < v["visual"]),
    Claim(
        "pb-target-most-fde", BASELINE_RESULTS, SECTION, "Target only captures most of the FDE improvement",
        "(No prompt - Target only) is more than half of (No prompt - BBox + visual) in FDE",
        _some(key("No prompt", "FDE (cm)"), key("Target only", "FDE (cm)"), key("BBox + visual", "FDE (cm)")),
        holds=lambda v: (lambda n, t, b: (n - t) > 0.5 * (n - b) and n > b)(
            v["No prompt|FDE (cm)"], v["Target only|FDE (cm)"], v["BBox + visual|FDE (cm)"])),
    Claim(
        "pb-full-prompt-further", BASELINE_RESULTS, SECTION,
        "while the full prompt further improves Pos. L2 and S@5/10",
        "BBox + visual beats Target only in Pos. L2, S@5 and S@10",
        {key(r, col): _all[key(r, col)] for r in ("Target only", "BBox + visual") for col, _ in _FURTHER},
        holds=lambda v: every([((v[key("BBox + visual", col)] - v[key("Target only", col)]) *
                                (1 if d == Expect.HIGHER else -1) > 0, f"not better in {col}") for col, d in _FURTHER]),
        diffs=tuple(Diff(key("BBox + visual", col), key("Target only", col), d) for col, d in _FURTHER)),
    Claim(
        "abstract-prompting-reduces-errors", BASELINE_RESULTS, "Abstract",
        "Across three training seeds, spatial prompting consistently reduces translation and endpoint errors "
        "relative to a no-prompt baseline",
        "every spatial prompt has lower Pos. L2 and FDE than No prompt",
        grid(BASELINE_RESULTS, PROMPT_ROWS, ("Pos. L2 (cm)", "FDE (cm)")),
        holds=lambda v: lower_than(v, [key(p, col) for p in _SPATIAL_PROMPTS for col in ("Pos. L2 (cm)", "FDE (cm)")],
                                   lambda k: "No prompt|" + k.split("|")[1]),
        diffs=tuple(Diff(key(p, col), key("No prompt", col), Expect.LOWER) for p in _SPATIAL_PROMPTS
                    for col in ("Pos. L2 (cm)", "FDE (cm)")),
        partial=True),
    Claim(
        "conclusion-complementary", BASELINE_RESULTS, "Conclusion",
        "with Visual and BBox+Visual prompts offering complementary advantages",
        "Visual beats BBox + visual in some metric and BBox + visual beats Visual in another",
        grid(BASELINE_RESULTS, ("Visual", "BBox + visual"), MAIN_COLUMNS),
        holds=lambda v: (lambda wins: wins[0] > 0 and wins[1] > 0)(
            [sum(((v[key(a, col)] < v[key(b, col)]) if col in LOWER_IS_BETTER else
                  (v[key(a, col)] > v[key(b, col)])) for col in MAIN_COLUMNS)
             for a, b in (("Visual", "BBox + visual"), ("BBox + visual", "Visual"))])),
)
