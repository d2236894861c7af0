"""The probe's README block: the table and the finding sentence from hand-made probe results."""

from __future__ import annotations

import json
from pathlib import Path

from spvtp_bench.reference.probe import PROBE_FILES, probe_blocks, probe_finding, probe_table


def _result(weights: str, size: int, drawn: tuple[float, float], plain: tuple[float, float],
            width: tuple[float, float]) -> dict:
    def row(boxes: bool, r2: tuple[float, float]) -> dict:
        return {"boxes_drawn": boxes, "pooled_r2_object": 0.1, "pooled_r2_target": 0.2, "tokens_r2_object": r2[0],
                "tokens_r2_target": r2[1]}

    return {"backbone": "b", "backbone_image_size": size, "weights": weights, "token_shape": [5, 8],
            "line_width_px": {"vertical": width[0], "horizontal": width[1]},
            "rows": [row(True, drawn), row(False, plain)]}


def test_the_finding_gives_each_encoders_gain_range_and_the_outline_width() -> None:
    results = [_result("random init", 98, (0.50, 0.40), (0.50, 0.38), (1.15, 2.0)),
               _result("random init", 224, (0.60, 0.40), (0.61, 0.40), (2.62, 4.6)),
               _result("w.pth", 160, (0.80, 0.70), (0.60, 0.40), (1.88, 3.3))]
    text = probe_finding(results)
    assert "the pretrained EfficientNet-Lite0 +0.20 (object) and +0.30 (target)" in text
    assert "the randomly initialised ViT-S -0.01 to +0.00 (object) and +0.00 to +0.02 (target)" in text
    assert "over input sizes 98, 160, 224 px" in text and "1.15 to 2.62 px wide" in text
    table = probe_table(results)
    assert table.count("\n") == 1 + 2 * 3 and "| b (random init) | 98 | 5 x 8 | 1.15 / 2.00 | boxes drawn |" in table


def test_the_block_needs_every_committed_file(tmp_path: Path) -> None:
    folder = tmp_path / "synthetic-small" / "probe"
    folder.mkdir(parents=True)
    for name in PROBE_FILES[:-1]:
        (folder / f"{name}.json").write_text(json.dumps(_result("random init", 98, (0.5, 0.4), (0.5, 0.4), (1, 2))))
    assert probe_blocks(tmp_path) == {}
    (folder / f"{PROBE_FILES[-1]}.json").write_text(json.dumps(_result("w", 224, (0.5, 0.4), (0.4, 0.3), (2, 4))))
    assert list(probe_blocks(tmp_path)) == ["probe-small"]
