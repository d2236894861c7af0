"""The LeRobot tests in the Python 3.12 environment, from the main suite.

lerobot 0.7 needs Python >= 3.12 and the suite runs on the system Python (3.11 here), where the tests of
``tests/interop`` that need lerobot skip. ``.ci/run`` builds ``.venv312`` (``.ci/lerobot --build-only``: Python
3.12 with the README's ``[lerobot]`` install line, then pytest) before the README's test command; this test runs those files there and
fails with their output when they fail. Without that environment it skips, saying how to build it; on an
interpreter that has lerobot itself it skips too (the files run directly).

The sub-suite takes minutes (each ``lerobot-train`` and LeRobot prediction is a process of its own), so it starts
in the background as soon as this test is collected (``tests/conftest.py`` calls :func:`start_in_background`)
and runs beside the rest of the suite; the test waits for it. It runs in a temporary folder of its own
(``--basetemp``), and a run left when the session ends early is stopped.
"""

from __future__ import annotations

import atexit
import importlib.util
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
VENV = Path(os.environ.get("SPVTP_LEROBOT_VENV", REPO / ".venv312"))
FILES = ("tests/interop/test_lerobot_export.py", "tests/interop/test_lerobot_predictor.py",
         "tests/interop/test_lerobot_reference.py", "tests/interop/test_lerobot_recipe.py")

#: the background run: its process, its output file and its temporary folder (set by start_in_background)
_RUN: dict[str, object] = {}


def _skip_reason() -> str | None:
    if importlib.util.find_spec("lerobot") is not None:
        return "this interpreter has lerobot: the LeRobot test files run directly"
    if not (VENV / "bin" / "python").is_file():
        return f"no Python 3.12 LeRobot environment at {VENV}: build it with `.ci/lerobot --build-only`"
    return None


def _start() -> None:
    python = VENV / "bin" / "python"
    probe = subprocess.run([str(python), "-c", "import lerobot, spvtp_bench"], capture_output=True, text=True)
    if probe.returncode != 0:
        _RUN["error"] = f"{python} cannot import lerobot and spvtp_bench: {probe.stderr.strip()[-500:]}"
        return
    files = [f for f in FILES if (REPO / f).is_file()]
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST_")}
    folder = Path(tempfile.mkdtemp(prefix="spvtp-py312-"))
    out = open(folder / "output.txt", "w+", encoding="utf-8")  # closed by _finish or _stop
    # the project's addopts (-q) are replaced, so the summary line ("N passed ...") is printed
    proc = subprocess.Popen([str(python), "-m", "pytest", *files, "-o", "addopts=", "-q", "-p", "no:cacheprovider",
                             "-rs", "--basetemp", str(folder / "tmp")], cwd=REPO, env=env, stdout=out,
                            stderr=subprocess.STDOUT, text=True)
    _RUN.update(proc=proc, out=out, folder=folder)
    atexit.register(_stop)


def start_in_background() -> None:
    """Start the Python 3.12 sub-suite now (once), unless this test will skip."""
    if not _RUN and _skip_reason() is None:
        _start()


def _stop() -> None:
    """Stop a run the session left (an early exit), and remove its folder."""
    proc = _RUN.get("proc")
    if isinstance(proc, subprocess.Popen) and proc.poll() is None:
        proc.kill()
        proc.wait()
    out = _RUN.get("out")
    if out is not None and hasattr(out, "close"):
        out.close()
    folder = _RUN.get("folder")
    if isinstance(folder, Path):
        shutil.rmtree(folder, ignore_errors=True)


def _finish() -> tuple[int, str]:
    """Wait for the run; its exit code and output."""
    proc, out = _RUN["proc"], _RUN["out"]
    assert isinstance(proc, subprocess.Popen) and hasattr(out, "read")
    code = proc.wait()
    out.seek(0)
    text = out.read()
    _stop()
    return code, text


def test_the_lerobot_tests_pass_on_python312() -> None:
    reason = _skip_reason()
    if reason is not None:
        pytest.skip(reason)
    start_in_background()  # already running when the suite was collected with this test in it
    if "error" in _RUN:
        pytest.fail(str(_RUN["error"]))
    code, output = _finish()
    tail = output[-6000:]
    assert code == 0, f"the LeRobot tests failed on Python 3.12:\n{tail}"
    summary = [line for line in output.splitlines() if line.strip()][-1]
    assert " passed" in summary and "skipped" not in summary and "failed" not in summary, \
        f"the LeRobot tests did not all run on Python 3.12:\n{tail}"
