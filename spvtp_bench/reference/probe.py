"""The prompt-readability probe's table and finding (``spvtp-bench spot probe``; the committed results are
``reference_results/synthetic-<scale>/probe/*.json``), rendered from its JSON: no torch here."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ..paths import REFERENCE_ROOT
from .baselines import scale_dir

#: the committed probe files in the order the README shows them
PROBE_FILES = ("vits-98", "vits-224", "effl0-98-s3", "effl0-160-s3", "effl0-224-final")


def probe_table(results: list[dict[str, Any]]) -> str:
    """A Markdown table of several probe results (one row per encoder and rendering)."""
    lines = ["| encoder | input px | tokens | line width px (v / h) | first frame | R^2 object, pooled | "
             "R^2 target, pooled | R^2 object, all tokens | R^2 target, all tokens |",
             "|---|---|---|---|---|---|---|---|---|"]
    for res in results:
        lw = res["line_width_px"]
        name = f"{res['backbone']} ({'pretrained' if res['weights'] != 'random init' else 'random init'})"
        for r in res["rows"]:
            lines.append(f"| {name} | {res['backbone_image_size']} | {res['token_shape'][0]} x {res['token_shape'][1]} | "
                         f"{lw['vertical']:.2f} / {lw['horizontal']:.2f} | {'boxes drawn' if r['boxes_drawn'] else 'no boxes'} | "
                         f"{r['pooled_r2_object']:.2f} | {r['pooled_r2_target']:.2f} | {r['tokens_r2_object']:.2f} | "
                         f"{r['tokens_r2_target']:.2f} |")
    return "\n".join(lines)


def _gains(res: dict[str, Any]) -> tuple[float, float]:
    """Drawing the boxes minus not drawing them: the all-token R^2 of the object's and the target's centre."""
    drawn = next(r for r in res["rows"] if r["boxes_drawn"])
    plain = next(r for r in res["rows"] if not r["boxes_drawn"])
    return (drawn["tokens_r2_object"] - plain["tokens_r2_object"], drawn["tokens_r2_target"] - plain["tokens_r2_target"])


def _signed(x: float) -> str:
    return f"{x:+.2f}".replace("-0.00", "+0.00")


def _span(values: list[float]) -> str:
    lo, hi = _signed(min(values)), _signed(max(values))
    return lo if lo == hi else f"{lo} to {hi}"


def probe_finding(results: list[dict[str, Any]]) -> str:
    """The sentence the README quotes: what drawing the boxes adds to each encoder's tokens, and the outline's
    width at the encoders' inputs."""
    random = [r for r in results if r["weights"] == "random init"]
    trained = [r for r in results if r["weights"] != "random init"]
    parts = []
    for label, group in (("the pretrained EfficientNet-Lite0", trained), ("the randomly initialised ViT-S", random)):
        if group:
            g = [_gains(r) for r in group]
            parts.append(f"{label} {_span([x for x, _ in g])} (object) and {_span([y for _, y in g])} (target)")
    widths = [min(r["line_width_px"].values()) for r in results]
    sizes = sorted({r["backbone_image_size"] for r in results})
    return ("Drawing the boxes changes the all-token R^2 of the box centres by " + "; ".join(parts)
            + f", over input sizes {', '.join(map(str, sizes))} px; the outline is {min(widths):.2f} to "
            f"{max(widths):.2f} px wide at the encoders' inputs (its narrower axis).")


def probe_blocks(reference_root: str | Path = REFERENCE_ROOT, scales: tuple[str, ...] = ("small",)) -> dict[str, str]:
    """The README's probe block per scale (``probe-<scale>``), where its folder holds the committed files."""
    blocks = {}
    for scale in scales:
        folder = scale_dir(scale, reference_root) / "probe"
        files = [folder / f"{name}.json" for name in PROBE_FILES]
        if not all(f.is_file() for f in files):
            continue
        results = [json.loads(f.read_text(encoding="utf-8")) for f in files]
        blocks[f"probe-{scale}"] = probe_table(results) + "\n\n" + probe_finding(results)
    return blocks
