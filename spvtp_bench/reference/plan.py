"""The plan engine of the reference regenerations: named steps run in order, resumable, timed, collected.

A plan is a list of :class:`Step`: each one command (``python -m <module> <args>``, ``{W}`` standing for the
scratch folder), its stage, a unique name (its log file's) and the output that shows it complete. The order is
the dependency: a step runs after every step before it, except that consecutive steps of a parallel stage
(:data:`PARALLEL_STAGES`, the trainings) are independent of each other and run ``jobs`` at a time. A plan module
(``spot``, ``lerobot``) lists its steps and collects their outputs; this module holds what they share:

- :class:`Runner` runs the steps as processes from the repository root, each logged to ``<work>/logs/<name>.log``,
  skipping a step that is done already (:meth:`Runner.done`: its ``done_when`` file exists; a plan's runner adds
  its own rules), so an interrupted regeneration resumes where it stopped; it sums the seconds of each stage and
  step. :func:`timing_kept` adds them to those of the earlier runs of the plan (``timing.json``).
- :func:`commands_text` renders ``commands.md``, the plan as a shell session; :func:`option_flags` the options
  of a ``reference`` command line that differ from the defaults.
- Collecting: :func:`score_files` reads a ``score`` output folder as reference files; :func:`write_reference_folder`
  builds the committed folder aside (machine paths scrubbed, :func:`scrub`) and swaps it in whole, each run record
  of its ``runs.json`` naming the sha256 of its committed predictions (:func:`committed_file_ok` checks one).

Nothing here imports torch: the commands do.
"""

from __future__ import annotations

import json
import os
import shlex
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import partial
from itertools import takewhile
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from ..io import atomic_write_json, atomic_write_text
from ..paths import PROTOCOLS_ROOT

W = "{W}"  # the scratch folder in a command's arguments; shown as $W in commands.md
#: the console command of each module a step runs
PROGRAMS = {"spvtp_bench": "spvtp-bench", "lerobot.scripts.lerobot_train": "lerobot-train"}
#: the stages whose consecutive steps run ``jobs`` at a time: trainings, independent of each other
PARALLEL_STAGES = frozenset({"train"})
#: the stages whose ``--out`` folder is removed before they run: ``score`` rewrites it whole, never half-kept
REWRITTEN_STAGES = frozenset({"score"})
#: the committed per-seed prediction files of a reference folder, ``predictions/<model>/seed<seed>.parquet``
PREDICTIONS_DIR = "predictions"
#: the columns of a ``score`` per_sample.parquet that a reference folder commits beside the scalar metric values:
#: what the claims resample (the per-step arrays, most of the file, are left)
SAMPLE_KEYS = ("condition", "seed", "sample_id", "episode_key", "scene")


@dataclass(frozen=True)
class Step:
    """One command of a plan.

    Attributes:
        stage: what it does (synth, gt, features, train, predict, score, compare, ...): its ``commands.md``
            heading, and whether it runs in parallel (:data:`PARALLEL_STAGES`).
        args: its arguments, ``{W}`` standing for the scratch folder.
        done_when: the file that shows it is complete (None: always run, unless a plan's runner says otherwise).
        name: a short unique name (its log file's).
        module: the Python module run with ``args`` (``python -m``); ``spvtp_bench`` unless another program's.
    """

    stage: str
    args: tuple[str, ...]
    done_when: str | None = None
    name: str = ""
    module: str = "spvtp_bench"

    @property
    def parallel(self) -> bool:
        return self.stage in PARALLEL_STAGES

    def argv(self, work: Path) -> list[str]:
        return [a.replace(W, str(work)) for a in self.args]

    def out(self, work: Path) -> Path | None:
        """The ``--out`` path, if any."""
        argv = self.argv(work)
        return Path(argv[argv.index("--out") + 1]) if "--out" in argv else None

    def option(self, name: str) -> str | None:
        """The value of option ``name`` (``--variant``...), if given."""
        i = self.args.index(name) + 1 if name in self.args else len(self.args)
        return self.args[i] if i < len(self.args) else None

    def shown(self) -> str:
        """The command as typed in a shell with ``$W`` set."""
        program = PROGRAMS.get(self.module, f"python -m {self.module}")
        return program + " " + " ".join(f'"{a.replace(W, "$W")}"' if W in a else shlex.quote(a) for a in self.args)


# ----------------------------------------------------------------------------------------------------------
# running


def _same_stage(stage: str, step: Step) -> bool:
    return step.stage == stage


@dataclass
class Runner:
    """Runs plan steps as processes from the repository root, with the scratch folder's caches.

    A plan's runner subclasses it where its steps need more: :meth:`done` for its own rules of completeness,
    :meth:`env` for the processes' environment, :meth:`run_one` for a program's own way to resume."""

    work: Path
    jobs: int = 1
    echo: Callable[[str], None] = print
    cwd: Path = field(default_factory=lambda: PROTOCOLS_ROOT.parent)
    #: seconds per stage, per step (``step:<name>``) and per parallel group (``<stage>_wall``), of this run
    timing: dict[str, float] = field(default_factory=dict)
    #: the plan being run (a plan's rule may read it: a cache is needless once every step that reads it is done)
    steps: Sequence[Step] = ()

    def env(self) -> dict[str, str]:
        return {**os.environ, "SPVTP_CACHE_DIR": str(self.work / "cache"), "PYTHONUNBUFFERED": "1"}

    def done(self, step: Step) -> str | None:
        """Why ``step`` need not run (its ``done_when`` file, which exists), or None."""
        if step.done_when is None:
            return None
        path = Path(step.done_when.replace(W, str(self.work)))
        return str(path) if path.is_file() else None

    def run_one(self, step: Step) -> None:
        """Run ``step`` (done or not), its output to its log; a failure is one line naming the log."""
        argv = step.argv(self.work)
        log = self.work / "logs" / f"{step.name or step.stage}.log"
        out = step.out(self.work)
        if step.stage in REWRITTEN_STAGES and out is not None:
            shutil.rmtree(out, ignore_errors=True)
        t0 = time.perf_counter()
        with open(log, "w", encoding="utf-8") as fh:
            proc = subprocess.run([sys.executable, "-m", step.module, *argv], cwd=self.cwd, env=self.env(),
                                  stdout=fh, stderr=subprocess.STDOUT, check=False)
        dt = time.perf_counter() - t0
        self.timing[step.stage] = self.timing.get(step.stage, 0.0) + dt
        key = f"step:{step.name or step.stage}"  # each step too, for the record (summed over resumed runs)
        self.timing[key] = self.timing.get(key, 0.0) + dt
        if proc.returncode != 0:
            tail = [x.strip() for x in log.read_text(encoding="utf-8", errors="replace").splitlines() if x.strip()][-2:]
            raise ConfigError(f"`{step.shown()}` failed (exit {proc.returncode}): {' | '.join(tail)}",
                              where=str(log), fix="read the log, fix the cause and rerun: finished stages are kept")

    def _one(self, step: Step) -> None:
        why = self.done(step)
        if why is not None:
            self.echo(f"{step.name or step.stage}: done already ({why})")
            return
        self._start(step)

    def _start(self, step: Step) -> None:
        self.echo(f"$ {step.shown()}")
        self.run_one(step)

    def _parallel(self, group: list[Step]) -> None:
        """Run ``group`` ``jobs`` at a time; after a failure start no more, let the running ones finish, report all."""
        todo = []
        for s in group:
            why = self.done(s)
            if why is None:
                todo.append(s)
            else:
                self.echo(f"{s.name}: done already ({why})")
        self.echo(f"{group[0].stage}: {len(todo)} run(s), {self.jobs} at a time")
        stop = threading.Event()
        failures: list[str] = []

        def guarded(step: Step) -> None:
            if stop.is_set():
                return
            try:
                self._start(step)
            except Exception as exc:
                stop.set()  # set in the worker, before it can take the next queued step
                failures.append(str(exc))

        with ThreadPoolExecutor(max_workers=max(1, self.jobs)) as pool:
            list(pool.map(guarded, todo))
        if failures:
            raise ConfigError(f"{len(failures)} training(s) failed: " + "; ".join(failures),
                              fix="fix the cause and rerun: finished trainings are kept, the others resume")

    def run(self, steps: Sequence[Step]) -> None:
        """Run ``steps`` in order, skipping those done already; a parallel stage's consecutive steps together."""
        (self.work / "logs").mkdir(parents=True, exist_ok=True)
        self.steps = steps
        i = 0
        while i < len(steps):
            stage = steps[i].stage
            if steps[i].parallel:
                group = list(takewhile(partial(_same_stage, stage), steps[i:]))
                t0 = time.perf_counter()
                self._parallel(group)
                self.timing[stage + "_wall"] = time.perf_counter() - t0
                i += len(group)
            else:
                self._one(steps[i])
                i += 1


def read_timing(folder: Path) -> dict[str, float]:
    """The seconds per stage that the earlier runs of a plan took, from its ``folder``'s timing.json (none yet:
    empty)."""
    try:
        return {k: float(v) for k, v in json.loads((folder / "timing.json").read_text(encoding="utf-8")).items()}
    except (OSError, ValueError, TypeError, AttributeError):
        return {}


@contextmanager
def timing_kept(runner: Runner, folder: Path) -> Iterator[dict[str, float]]:
    """Around a run of ``runner``: yields the dict that, once the block ends (a failure included), holds the
    seconds of each stage and step summed over this run and the earlier ones of ``folder/timing.json``, which is
    rewritten with them. Each plan keeps its own folder."""
    before = read_timing(folder)
    total: dict[str, float] = {}
    try:
        yield total
    finally:
        total.update({k: before.get(k, 0.0) + runner.timing.get(k, 0.0) for k in sorted({*before, *runner.timing})})
        atomic_write_json(folder / "timing.json", total)


def timing_record(timing: dict[str, float], note: str) -> dict[str, Any]:
    """A reference folder's ``timing.json``: the seconds of each stage and step (0.1 s), and ``note``."""
    return {**{k: round(v, 1) for k, v in sorted(timing.items())}, "note": note}


# ----------------------------------------------------------------------------------------------------------
# the commands as a user reads them


def commands_text(title: str, intro: str, steps: Sequence[Step], scratch: str, caches: str) -> str:
    """``commands.md``: ``title``, ``intro`` and the plan as a shell session (``$W`` set to ``scratch``, the
    caches, ``caches`` in words, under ``$W/cache``), each stage under a comment."""
    lines = [title, "", intro, "", "```bash", f"export W={scratch}",
             f"export SPVTP_CACHE_DIR=$W/cache   # {caches}"]
    stage = None
    for step in steps:
        if step.stage != stage:
            lines.append(f"# {step.stage}")
            stage = step.stage
        lines.append(step.shown())
    lines += ["```", ""]
    return "\n".join(lines)


def data_root(scale: str) -> str:
    """A plan's synthetic data root in its scratch folder, ``{W}/egospt-<scale>``."""
    return f"{W}/egospt-{scale}"


def manifest_path(scale: str) -> str:
    """The frozen manifest of a synthetic scale, relative to the repository root (where the steps run)."""
    return f"{PROTOCOLS_ROOT.name}/synthetic-{scale}/split_manifest.json"


def data_options(scale: str) -> tuple[str, ...]:
    """The data options of every command of a plan that reads samples."""
    return ("--data-root", data_root(scale), "--manifest", manifest_path(scale))


def option_flags(o: Any, default: Any, names: Sequence[str]) -> list[str]:
    """``--name value`` of each field of ``names`` in which options ``o`` differ from ``default``."""
    return [f"--{name.replace('_', '-')} {getattr(o, name)}" for name in names
            if getattr(o, name) != getattr(default, name)]


def check_resamples(resamples: int) -> None:
    """Refuse a bootstrap size that ``compare`` would refuse, before the plan runs."""
    from ..scoring import MAX_RESAMPLES, MIN_RESAMPLES

    if not MIN_RESAMPLES <= resamples <= MAX_RESAMPLES:
        raise ConfigError(f"--resamples {resamples} is outside {MIN_RESAMPLES:,}..{MAX_RESAMPLES:,} (what compare "
                          "accepts)", fix="pass --resamples 10000, the paper's")


# ----------------------------------------------------------------------------------------------------------
# collecting


def read_json(path: Path, what: str, command: str = "spot reference") -> Any:
    """The JSON document ``what`` at ``path``; a missing or unreadable one is one line saying to rerun."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"no {what}", where=str(path), fix=f"rerun `spvtp-bench {command}` with the same "
                          "options: it runs what is missing") from None
    except ValueError as exc:
        raise ConfigError(f"unreadable {what} ({exc})", where=str(path), fix="delete it and rerun") from None


def checked_seeds(doc: dict[str, Any], seeds: Sequence[int], path: Path, command: str = "spot reference"
                  ) -> dict[str, Any]:
    """``doc`` once its ``seeds`` are the plan's ``seeds``."""
    if sorted(doc.get("seeds") or []) != sorted(seeds):
        raise ConfigError(f"holds seeds {doc.get('seeds')}, the plan {sorted(seeds)}", where=str(path),
                          fix=f"rerun `spvtp-bench {command}` with the options that made this folder")
    return doc


def existing_work(work: str | Path, command: str = "spot reference") -> Path:
    """The scratch folder of an earlier run of ``spvtp-bench <command>``, which must exist to be collected."""
    work = Path(work).expanduser()
    if not work.is_dir():
        raise ConfigError("the work folder does not exist", where=str(work),
                          fix=f"pass the --work folder of an earlier `spvtp-bench {command}`")
    return work


def score_files(ev: Path, prefix: str, seeds: Sequence[int], what: str, command: str = "spot reference"
                ) -> dict[str, Any]:
    """A score output folder's summaries as reference files ``<prefix>/<path in ev>``, once its
    ``all/summary.json`` is checked to hold the plan's seeds (segmentation.json, the ground truth's, is left)."""
    checked_seeds(read_json(ev / "all" / "summary.json", what), seeds, ev, command)
    return {f"{prefix}/{f.relative_to(ev).as_posix()}": read_json(f, "score output")
            for f in sorted(ev.rglob("summary.json"))}


def scrub(obj: Any, roots: Sequence[tuple[str, str]]) -> Any:
    """``obj`` with machine paths (keys and values) replaced by their placeholders (``$W`` for the scratch
    folder), so the committed files do not name this machine."""
    if isinstance(obj, str):
        for path, placeholder in roots:
            obj = obj.replace(path, placeholder)
        return obj
    if isinstance(obj, list):
        return [scrub(x, roots) for x in obj]
    if isinstance(obj, dict):
        return {scrub(k, roots): scrub(v, roots) for k, v in obj.items()}
    return obj


def machine_roots(work: Path) -> list[tuple[str, str]]:
    """(path, placeholder) of this machine's folders in a plan's outputs: the scratch folder ``$W`` (and its
    data root, where that is a link), the repository ``$REPO``; longest first."""
    roots = {str(work): "$W", str(work.resolve()): "$W", str(PROTOCOLS_ROOT.parent): "$REPO"}
    data = next(work.glob("egospt-*"), None)
    if data is not None and data.is_symlink():
        roots[str(data.resolve())] = f"$W/{data.name}"
    return sorted(roots.items(), key=lambda kv: -len(kv[0]))  # longest first: a path inside another


def markdown_roots(roots: Sequence[tuple[str, str]]) -> list[tuple[str, str]]:
    """``roots`` also as Markdown prints them (``_`` as ``\\_``, ...: a report renders paths escaped), for
    :func:`scrub` of a Markdown text; the escaped forms first, longest first."""
    from ..reporting.paper.tables import md_escape

    escaped = [(md_escape(p), md_escape(ph)) for p, ph in roots if md_escape(p) != p]
    return [*sorted(escaped, key=lambda kv: -len(kv[0])), *roots]


def unscrub_roots(work: Path) -> list[tuple[str, str]]:
    """The inverse of :func:`machine_roots` for a committed file brought into ``work``: placeholders -> paths."""
    return [("$REPO", str(PROTOCOLS_ROOT.parent)), ("$W", str(work))]


def copy_predictions(src: Path, dest: Path, roots: Sequence[tuple[str, str]],
                     columns: Sequence[str] | None = None) -> None:
    """Copy a predictions (or per-sample) file, its columns (all, or ``columns``) as they are, its metadata with
    machine paths replaced (the checkpoint path in ``spvtp.predictor_options``)."""
    import pyarrow.parquet as pq

    from ..io import atomic_path

    table = pq.read_table(src, columns=None if columns is None else list(columns))
    meta = {k: scrub(v.decode("utf-8"), roots).encode("utf-8") for k, v in (table.schema.metadata or {}).items()}
    dest.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(dest, suffix=".parquet") as tmp:
        pq.write_table(table.replace_schema_metadata(meta), tmp)


def write_reference_folder(dest: Path, work: Path, files: dict[str, Any], predictions: dict[str, Path],
                           texts: dict[str, str], samples: dict[str, Path] | None = None) -> Path:
    """Build a reference folder aside from ``files`` (JSON), ``predictions`` (copied) and ``samples``
    (``score``'s per_sample.parquet files, their ``SAMPLE_KEYS`` and scalar values copied), the machine paths of
    ``work`` in all of them scrubbed, and ``texts`` (written as given), then swap it in whole for ``dest``;
    returns ``dest``."""
    import tempfile

    from ..metrics.core import VALUE_KEYS

    roots = machine_roots(work)
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}-new-", dir=dest.parent))
    old = dest.with_name(f".{dest.name}-old-{os.getpid()}")
    try:
        for rel, src in predictions.items():
            copy_predictions(src, tmp / rel, roots)
        for rel, doc in files.items():
            if rel == "runs.json":  # each run's record names the sha256 of its committed file
                doc = with_predictions_sha(doc, tmp)
            atomic_write_json(tmp / rel, scrub(doc, roots))
        for rel, src in (samples or {}).items():
            copy_predictions(src, tmp / rel, roots, (*SAMPLE_KEYS, *VALUE_KEYS))
        for rel, text in texts.items():
            atomic_write_text(tmp / rel, text)
        if dest.exists():
            dest.rename(old)
        tmp.rename(dest)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        shutil.rmtree(old, ignore_errors=True)
    return dest


def with_predictions_sha(doc: dict[str, Any], folder: Path) -> dict[str, Any]:
    """``runs.json``'s document with each run's ``predictions_sha256``: of the file it committed in ``folder``
    (``predictions/<variant or policy>/seed<seed>.parquet``), so a later plan reuses it only while it is intact."""
    from ..io import sha256_file

    runs = []
    for r in doc.get("runs") or []:
        f = folder / PREDICTIONS_DIR / str(r.get("variant") or r.get("policy")) / f"seed{r.get('seed')}.parquet"
        runs.append({**r, "predictions_sha256": sha256_file(f)} if f.is_file() else r)
    return {**doc, "runs": runs}


def committed_file_ok(path: Path, record: dict[str, Any]) -> bool:
    """Whether ``path`` is the predictions file ``record`` was committed with: its sha256 is the record's
    ``predictions_sha256`` (a record without one, or a truncated or edited file, stands for nothing)."""
    from ..io import sha256_file

    want = record.get("predictions_sha256")
    try:
        return isinstance(want, str) and path.is_file() and sha256_file(path) == want
    except OSError:
        return False
