"""The prompt-readability probe: ridge against the primal closed form, R^2 by hand, line widths, the command."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

for _m in ("torch", "timm", "safetensors"):
    pytest.importorskip(_m, reason=f"SPOT tests need the [spot] extra ({_m} is missing): pip install -e '.[spot]'")

from click.testing import CliRunner  # noqa: E402
from spvtp_baselines.spot.probe import choose_alpha, line_width_px, r2, ridge_fit_predict  # noqa: E402

from spvtp_bench.cli import main  # noqa: E402
from spvtp_bench.data.config import SampleConfig  # noqa: E402


def test_dual_ridge_equals_the_primal_closed_form() -> None:
    rng = np.random.default_rng(0)
    x, y, t = rng.normal(size=(30, 50)), rng.normal(size=(30, 4)), rng.normal(size=(7, 50))
    alpha = 3.0
    mu, sd = x.mean(0), x.std(0) + 1e-8
    a, b = (x - mu) / sd, (t - mu) / sd
    w = np.linalg.solve(a.T @ a + alpha * np.eye(50), a.T @ (y - y.mean(0)))  # (X^T X + aI)^-1 X^T y
    np.testing.assert_allclose(ridge_fit_predict(x, y, t, alpha), b @ w + y.mean(0), atol=1e-9)


def test_r2_by_hand_and_alpha_choice() -> None:
    y = np.array([[1.0], [2.0], [3.0]])
    np.testing.assert_allclose(r2(y, np.array([[1.0], [2.0], [4.0]])), [1 - 1 / 2])
    np.testing.assert_allclose(r2(y, np.full((3, 1), 2.0)), [0.0])
    rng = np.random.default_rng(1)
    x = rng.normal(size=(60, 3))
    clean = x @ np.array([[1.0], [-2.0], [0.5]])
    assert choose_alpha(x, clean) == 0.01  # noiseless linear data wants the least penalty


def test_line_width_follows_both_resizes() -> None:
    # 256 x 144 source: 3 px outline (ceil(2 * 256 / 224)); squash to 224 then 98: x 224/256 * 98/224, y 224/144 * 98/224
    v, h = line_width_px((144, 256), SampleConfig(), 98)
    assert v == pytest.approx(3 * 98 / 256) and h == pytest.approx(3 * 98 / 144)
    v, h = line_width_px((144, 256), SampleConfig(), 224)  # at the paper's input: the rule's 2 px at least
    assert v == pytest.approx(3 * 224 / 256) == 2.625 and h == pytest.approx(3 * 224 / 144) and min(v, h) >= 2
    v, h = line_width_px((1080, 1920), SampleConfig(), 224)  # an 18 px outline on 1080p (ceil(3840 / 224))
    assert v == pytest.approx(18 * 224 / 1920) == 2.1 and h == pytest.approx(18 * 224 / 1080)
    # center_crop scales both axes by the short side: 224 / 144 at synthetic-small
    v, h = line_width_px((144, 256), SampleConfig(resize="center_crop"), 224)
    assert v == pytest.approx(3 * 224 / 144) and h == pytest.approx(3 * 224 / 144)


def test_probe_command_on_tiny(tiny_root: Path, tiny_manifest_path: Path, tmp_path: Path) -> None:
    out = tmp_path / "probe.json"
    r = CliRunner().invoke(main, ["spot", "probe", "--data-root", str(tiny_root), "--manifest", str(tiny_manifest_path),
                                  "--preset", "tiny", "--out", str(out), "--quiet"])
    assert r.exit_code == 0, r.output
    res = json.loads(out.read_text())
    assert [row["variant"] for row in res["rows"]] == ["vision_bbox", "bbox"]
    assert [row["boxes_drawn"] for row in res["rows"]] == [True, False]
    assert all(np.isfinite(row[k]) for row in res["rows"] for k in row if k.endswith(("object", "target")))
    assert res["weights"] == "random init" and "| boxes drawn |" in r.output
