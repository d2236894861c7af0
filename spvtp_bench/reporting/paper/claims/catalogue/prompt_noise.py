"""Additional Prompt Analyses, on prompt noise: jittered, scaled and missing boxes (``prompt-noise``)."""

from __future__ import annotations

from ..forms import grid, key, rel, stated, strictly
from ..model import Claim, Diff, Expect
from .vocabulary import NOISE_ROWS, PROMPT_NOISE

SECTION = "Additional Prompt Analyses"
JITTERS = ("Jitter 2%", "Jitter 5%", "Jitter 10%", "Jitter 20%")
SCALES = ("Scale 0.8", "Scale 0.9", "Scale 1.1", "Scale 1.2")

_noise = grid(PROMPT_NOISE, ("Correct prompt", *NOISE_ROWS), ("FDE (cm)", "Rot. geo. (deg)", ("Combined@5/10 (%)", 1)))
#: the cells the sentences compare with
_FDE = key("Correct prompt", "FDE (cm)")
_ROTATION = key("Correct prompt", "Rot. geo. (deg)")
_COMBINED10 = key("Correct prompt", "Combined@5/10 (%)", None, 1)
#: Combined@10 at no jitter, then at each jitter
_JITTER_COMBINED10 = [key(r, "Combined@5/10 (%)", None, 1) for r in ("Correct prompt", *JITTERS)]
_NO_TARGET_COMBINED10 = key("Missing target", "Combined@5/10 (%)", None, 1)
_NO_OBJECT_COMBINED10 = key("Missing object", "Combined@5/10 (%)", None, 1)

CLAIMS = (
    Claim(
        "pn-center-monotonic", PROMPT_NOISE, SECTION, "Center perturbations cause monotonic degradation",
        "FDE rises and Combined@10 falls with every step of jitter (0, 2, 5, 10, 20%)", _noise,
        holds=lambda v: strictly([v[key(r, "FDE (cm)")] for r in ("Correct prompt", *JITTERS)], "up")
        and strictly([v[key(r, "Combined@5/10 (%)", None, 1)] for r in ("Correct prompt", *JITTERS)], "down"),
        diffs=(Diff(key("Jitter 20%", "FDE (cm)"), _FDE, Expect.HIGHER),)),
    Claim(
        "pn-scale-little-effect", PROMPT_NOISE, SECTION, "whereas moderate box scaling has little effect",
        "every box scale changes FDE by less than 5% jitter does", _noise,
        holds=lambda v: max(abs(rel(v[key(s, "FDE (cm)")], v[_FDE])) for s in SCALES) <
        abs(rel(v[key("Jitter 5%", "FDE (cm)")], v[_FDE]))),
    Claim(
        "pn-missing-target-worse", PROMPT_NOISE, SECTION,
        "Missing-target performance is substantially worse than missing-object performance",
        "FDE without the target is higher than without the object", _noise,
        holds=lambda v: v[key("Missing target", "FDE (cm)")] > v[key("Missing object", "FDE (cm)")],
        diffs=(Diff(key("Missing target", "FDE (cm)"), key("Missing object", "FDE (cm)"), Expect.HIGHER),)),
    Claim(
        "pn-correct-fde", PROMPT_NOISE, SECTION, "Relative to the correct-prompt FDE of 11.47 cm",
        "a value (no direction)", {_FDE: _noise[_FDE]}, stated("11.47", unit=" cm"), compute=lambda v: [v[_FDE]],
        paper_only=True),
    Claim(
        "pn-jitter-dose-response", PROMPT_NOISE, SECTION,
        "2% jitter changes FDE by only +2.03%, but 5%, 10%, and 20% jitter increase it by 7.90%, 23.87%, and 52.80%, "
        "respectively",
        "FDE's change against the correct prompt grows with jitter and is positive from 5% on", _noise,
        stated("2.03", "7.90", "23.87", "52.80", unit="%"),
        compute=lambda v: [rel(v[key(j, "FDE (cm)")], v[_FDE]) for j in JITTERS],
        holds=lambda v: (lambda d: strictly(d, "up") and d[1] > 0)(
            [rel(v[key(j, "FDE (cm)")], v[_FDE]) for j in JITTERS]),
        diffs=tuple(Diff(key(j, "FDE (cm)"), _FDE, Expect.HIGHER) for j in JITTERS[1:])),
    Claim(
        "pn-combined-falls", PROMPT_NOISE, SECTION,
        "Combined@10 correspondingly falls from 38.67% to 38.06%, 35.01%, 27.86%, and 24.95%",
        "Combined@10 falls with every step of jitter", {k: _noise[k] for k in _JITTER_COMBINED10},
        stated("38.67", "38.06", "35.01", "27.86", "24.95", unit="%"),
        compute=lambda v: [v[k] for k in _JITTER_COMBINED10],
        holds=lambda v: strictly([v[k] for k in _JITTER_COMBINED10], "down"),
        diffs=(Diff(_JITTER_COMBINED10[-1], _JITTER_COMBINED10[0], Expect.LOWER),)),
    Claim(
        "pn-scale-fde-range", PROMPT_NOISE, SECTION,
        "Changing box scale from 0.8x to 1.2x has a much smaller effect: FDE remains within -1.10% to +1.39% of the "
        "correct-prompt value",
        "every box scale changes FDE by less than 5% jitter does", _noise, stated("-1.10", "1.39", unit="%"),
        compute=lambda v: [min(rel(v[key(s, "FDE (cm)")], v[_FDE]) for s in SCALES),
                           max(rel(v[key(s, "FDE (cm)")], v[_FDE]) for s in SCALES)],
        holds=lambda v: max(abs(rel(v[key(s, "FDE (cm)")], v[_FDE])) for s in SCALES) <
        abs(rel(v[key("Jitter 5%", "FDE (cm)")], v[_FDE]))),
    Claim(
        "pn-scale-combined-range", PROMPT_NOISE, SECTION, "and Combined@10 remains between 36.88% and 38.93%",
        "every box scale moves Combined@10 less than 10% jitter does", _noise, stated("36.88", "38.93", unit="%"),
        compute=lambda v: [min(v[key(s, "Combined@5/10 (%)", None, 1)] for s in SCALES),
                           max(v[key(s, "Combined@5/10 (%)", None, 1)] for s in SCALES)],
        holds=lambda v: max(abs(v[key(s, "Combined@5/10 (%)", None, 1)] - v[_COMBINED10]) for s in SCALES) <
        abs(v[key("Jitter 10%", "Combined@5/10 (%)", None, 1)] - v[_COMBINED10])),
    Claim(
        "pn-missing-fde", PROMPT_NOISE, SECTION,
        "Finally, removing the target increases FDE by 59.25%, compared with 15.49% when removing the object",
        "removing either prompt raises FDE, removing the target more", _noise, stated("59.25", "15.49", unit="%"),
        compute=lambda v: [rel(v[key("Missing target", "FDE (cm)")], v[_FDE]),
                           rel(v[key("Missing object", "FDE (cm)")], v[_FDE])],
        holds=lambda v: v[key("Missing target", "FDE (cm)")] > v[key("Missing object", "FDE (cm)")] > v[_FDE],
        diffs=(Diff(key("Missing object", "FDE (cm)"), _FDE, Expect.HIGHER),
               Diff(key("Missing target", "FDE (cm)"), _FDE, Expect.HIGHER))),
    Claim(
        "pn-missing-combined", PROMPT_NOISE, SECTION, "and reduces Combined@10 to 29.14% rather than 31.74%",
        "Combined@10 is lower without the target than without the object",
        {_NO_TARGET_COMBINED10: _noise[_NO_TARGET_COMBINED10], _NO_OBJECT_COMBINED10: _noise[_NO_OBJECT_COMBINED10]},
        stated("29.14", "31.74", unit="%"), compute=lambda v: [v[_NO_TARGET_COMBINED10], v[_NO_OBJECT_COMBINED10]],
        holds=lambda v: v[_NO_TARGET_COMBINED10] < v[_NO_OBJECT_COMBINED10],
        diffs=(Diff(_NO_TARGET_COMBINED10, _NO_OBJECT_COMBINED10, Expect.LOWER),)),
    Claim(
        "pn-rotation-range", PROMPT_NOISE, SECTION,
        "Rotation changes are comparatively modest (mean Rot. geo. stays between 9.77° and 11.28° across all "
        "perturbations), so prompt corruption primarily redirects translation",
        "the largest relative change of Rot. geo. over the perturbations is smaller than the largest of FDE", _noise,
        stated("9.77", "11.28", unit="°"),
        compute=lambda v: [min(v[key(r, "Rot. geo. (deg)")] for r in NOISE_ROWS),
                           max(v[key(r, "Rot. geo. (deg)")] for r in NOISE_ROWS)],
        holds=lambda v: max(abs(rel(v[key(r, "Rot. geo. (deg)")], v[_ROTATION])) for r in NOISE_ROWS) <
        max(abs(rel(v[key(r, "FDE (cm)")], v[_FDE])) for r in NOISE_ROWS)),
)
