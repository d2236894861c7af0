"""The LeRobot tests in the Python 3.12 environment, from the main suite.

lerobot 0.7 needs Python >= 3.12 and the suite runs on the system Python (3.11 here), where the tests of
``tests/interop`` that need lerobot skip. ``.ci/run`` builds ``.venv312`` (``.ci/lerobot --build-only``: Python
3.12 with the README's ``[lerobot]`` install line, then pytest) before the README's test command; this test runs those files there and
fails with their output when they fail. Without that environment it skips, saying how to build it; on an
interpreter that has lerobot itself it skips too (the files run directly).
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
VENV = Path(os.environ.get("SPVTP_LEROBOT_VENV", REPO / ".venv312"))
FILES = ("tests/interop/test_lerobot_export.py", "tests/interop/test_lerobot_predictor.py",
         "tests/interop/test_lerobot_reference.py", "tests/interop/test_lerobot_recipe.py")


def test_the_lerobot_tests_pass_on_python312() -> None:
    if importlib.util.find_spec("lerobot") is not None:
        pytest.skip("this interpreter has lerobot: the LeRobot test files run directly")
    python = VENV / "bin" / "python"
    if not python.is_file():
        pytest.skip(f"no Python 3.12 LeRobot environment at {VENV}: build it with `.ci/lerobot --build-only`")
    probe = subprocess.run([str(python), "-c", "import lerobot, spvtp_bench"], capture_output=True, text=True)
    if probe.returncode != 0:
        pytest.fail(f"{python} cannot import lerobot and spvtp_bench: {probe.stderr.strip()[-500:]}")
    files = [f for f in FILES if (REPO / f).is_file()]
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST_")}
    # the project's addopts (-q) are replaced, so the summary line ("N passed ...") is printed
    proc = subprocess.run([str(python), "-m", "pytest", *files, "-o", "addopts=", "-q", "-p", "no:cacheprovider",
                           "-rs"], cwd=REPO, env=env, capture_output=True, text=True)
    tail = (proc.stdout + proc.stderr)[-6000:]
    assert proc.returncode == 0, f"the LeRobot tests failed on Python 3.12:\n{tail}"
    summary = [line for line in proc.stdout.splitlines() if line.strip()][-1]
    assert " passed" in summary and "skipped" not in summary and "failed" not in summary, \
        f"the LeRobot tests did not all run on Python 3.12:\n{tail}"
