"""The README's LeRobot recipe runs as printed, at the tiny scale: ACT and Diffusion Policy, each exported,
trained with ``lerobot-train``, predicted through ``--predictor lerobot`` and scored.

The lines are read from the README's generated ``lerobot-recipe`` block; only the placeholders (the data root
``R``, the manifest ``M``), the schedule (300 steps of batch 16 -> 4 of 4) and the folders change. Runs where
lerobot is installed (Python >= 3.12 and the ``[lerobot]`` extra: ``.venv312``, through
``tests/interop/test_python312.py``); skips elsewhere.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from spvtp_bench.paths import PROTOCOLS_ROOT

REPO = PROTOCOLS_ROOT.parent


def _recipe() -> list[list[str]]:
    text = (REPO / "README.md").read_text(encoding="utf-8")
    block = text.split("<!-- generated:lerobot-recipe -->", 1)[1].split("<!-- /generated -->", 1)[0]
    body = block.split("```bash", 1)[1].split("```", 1)[0].replace("\\\n", " ")
    return [shlex.split(line) for line in body.splitlines() if line.strip() and not line.startswith("#")]


def test_the_block_holds_the_install_then_both_policies() -> None:
    lines = _recipe()
    assert lines[0][:4] == ["python3.12", "-m", "venv", ".venv312"]
    trains = [x for x in lines if x[0].endswith("lerobot-train")]
    assert [next(a for a in t if a.startswith("--policy.type=")) for t in trains] == [
        "--policy.type=act", "--policy.type=diffusion"]
    assert sum(1 for x in lines if x[1:2] == ["score"]) == 2


def test_the_recipe_runs_as_printed_on_tiny(tiny_root: Path, tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("lerobot", minversion="0.7")
    bindir = Path(sys.executable).parent
    manifest = PROTOCOLS_ROOT / "synthetic-tiny" / "split_manifest.json"
    env = {**os.environ, "SPVTP_CACHE_DIR": str(tmp_path / "cache"), "SPVTP_HOME": str(tmp_path / "home"),
           "HF_HUB_OFFLINE": "1", "HF_LEROBOT_HOME": str(tmp_path / "lerobot-home")}
    small = {"--steps=300": "--steps=4", "--save_freq=300": "--save_freq=4", "--batch_size=16": "--batch_size=4",
             "--num_workers=1": "--num_workers=0"}
    scored = {}
    for argv in _recipe()[1:]:  # the venv is this interpreter's
        argv = [str(bindir / Path(a).name) if a.startswith(".venv312/bin/") else a for a in argv]
        argv = [small.get(a, a) for a in argv]
        argv = [{"R": str(tiny_root), "M": str(manifest)}.get(a, a) for a in argv]
        argv = [a.replace("/000300/", "/000004/") for a in argv]
        proc = subprocess.run(argv, cwd=tmp_path, env=env, capture_output=True, text=True)
        assert proc.returncode == 0, f"{shlex.join(argv)}\n{(proc.stdout + proc.stderr)[-3000:]}"
        if argv[1:2] == ["score"]:
            scored[argv[2]] = proc.stdout
    assert sorted(scored) == ["preds/act/seed42.parquet", "preds/diffusion/seed42.parquet"]
    for f, out in scored.items():
        assert re.search(r"FDE", out), out
        import pyarrow.parquet as pq

        meta = pq.read_schema(tmp_path / f).metadata
        assert meta[b"spvtp.model"].decode().startswith("lerobot-")
    notes = json.loads(pq.read_schema(tmp_path / "preds/diffusion/seed42.parquet").metadata[b"spvtp.notes"])
    assert notes["lerobot_policy_type"] == "diffusion" and notes["lerobot_inference_steps"] == 10
