"""The README's example predictor runs under every variant and condition, and its outputs validate and score."""

from __future__ import annotations

import re
from pathlib import Path

from click.testing import CliRunner

from spvtp_bench.cli import main
from spvtp_bench.harness.prompts import CONDITIONS, VARIANTS
from spvtp_bench.harness.registry import load_predictor
from spvtp_bench.harness.runner import RunSpec, open_validation, run_predictor
from spvtp_bench.protocol import load_manifest
from spvtp_bench.submission import load_gt, validate_predictions

README = Path(__file__).resolve().parents[2] / "README.md"


def readme_predictor(tmp_path: Path) -> Path:
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    code = next(b for b in blocks if "class TowardTarget" in b)
    assert len([line for line in code.strip().splitlines() if line.strip()]) <= 11
    path = tmp_path / "my_model.py"
    path.write_text(code)
    return path


def test_readme_predictor_everywhere(tiny_root: Path, tiny_manifest_path: Path, tiny_gt: Path, tmp_path: Path) -> None:
    model = readme_predictor(tmp_path)
    spec = RunSpec(data_root=str(tiny_root), manifest=load_manifest(tiny_manifest_path), cache_dir=str(tmp_path / "c"), limit=12)
    prepared = open_validation(spec)
    gt = load_gt(tiny_gt)
    outs = []
    for variant in VARIANTS:
        for condition in CONDITIONS:
            s = RunSpec(**{**spec.__dict__, "variant": variant, "condition": condition})
            p = load_predictor(f"{model}:TowardTarget")
            outs.append(run_predictor(p, s, tmp_path / f"{variant}-{condition}.parquet", "toward-target", progress=False, prepared=prepared))
    n = len(CONDITIONS)
    for k in range(len(VARIANTS)):  # one variant's conditions form one submission
        report = validate_predictions(outs[k * n : (k + 1) * n], gt, allow_partial=True)
        assert report.ok, [i.line() for i in report.issues]
        assert len(report.coverage) == n and all(c["n_scored"] == 12 for c in report.coverage.values())
    r = CliRunner().invoke(main, ["conformance", "--predictor", f"{model}:TowardTarget", "--samples", "6"])
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(main, ["score", *map(str, outs[:len(CONDITIONS)]), "--allow-partial", "--out", str(tmp_path / "e")])
    assert r.exit_code == 0, r.output
    assert "missing-target" in r.output
