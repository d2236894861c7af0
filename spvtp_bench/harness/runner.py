"""Run a predictor over the validation samples and write the predictions contract.

Sharding: ``--shard i/n`` takes the contiguous slice ``[N i / n, N (i + 1) / n)`` of the N samples (dataset
order), so every shard is valid, an empty one included (``n > N``, ``--limit 0``). Every rank is given the same
``--out`` (as ``accelerate launch`` and ``torchrun`` do) and keeps its own state under ``<out>.partial/``::

    <out>.partial/shard-<i>-of-<n>/run.json          the rank's settings (checked on resume)
    <out>.partial/shard-<i>-of-<n>/part-<k>.parquet  finished parts of PART_SIZE samples (resume skips them)
    <out>.partial/shard-<i>-of-<n>.parquet           the rank's finished shard

A rank that finishes writes its shard file; the rank that completes the set of n joins them into ``<out>``
(sorted by sample id) and removes ``<out>.partial/``, whatever the finishing order. Ranks on machines that do
not share a folder join by hand: ``spvtp-bench merge <out>.partial/shard-*-of-<n>.parquet --out <out>``.
Without sharding (``0/1``) the parts are joined straight into ``<out>``. A resumed, sharded-and-joined or
straight run of a deterministic predictor gives the same bytes.

A damaged part or shard file (unreadable, or with another number of rows than its slice), or a damaged
``run.json``, is reported with its path and removed, so the rerun recomputes it (and only it). Every batch's
output is checked as ``validate`` checks it before it is kept.

Nothing is overwritten by accident: ``<out>`` is never inside a ground-truth bundle or a data root, and an
existing ``<out>`` is replaced only when it holds this run's own predictions (same protocol, model, predictor
options, variant, condition, seed and sample count: a rerun or resume) or with ``overwrite=True``
(``--overwrite``). Settings a run takes are range-checked first (``check_spec``): seeds in ``[0, MAX_SEED]``.
"""

from __future__ import annotations

import json
import logging
import os
import re
import shutil
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..data.config import SampleConfig
from ..data.samples import episode_states
from ..errors import ConfigError, SubmissionError
from ..submission import DEFAULT_CONDITION, dataset_protocol_id, write_predictions
from ..values import quote
from .api import (
    PredictorContext,
    SampleBatch,
    check_output,
    ensure_setup,
    predict_batch,
    predictor_attr,
    reset_predictor,
)
from .first_frame import FirstFrames
from .prompts import PromptConditioner, check_condition, check_variant, coordinate_prompts

if TYPE_CHECKING:
    from ..data.dataset import EgoSPTDataset

PART_SIZE = 512
MAX_SEED = 2**32 - 1  # what every consumer of a seed takes: numpy (legacy and Generator), torch, Python's random
MAX_BATCH_SIZE = 2**31 - 1  # a batch never spans parts, so the effective batch is at most PART_SIZE
MAX_LIMIT = 2**63 - 1
log = logging.getLogger("spvtp_bench.harness")
_SHARD_NAME = re.compile(r"^shard-(\d+)-of-(\d+)(\.parquet)?$")


def parse_shard(text: str) -> tuple[int, int]:
    """``"i/n"`` -> (i, n) with 0 <= i < n; ``"auto"`` reads ``RANK``/``WORLD_SIZE`` (as set by
    ``accelerate launch`` or ``torchrun``), defaulting to 0/1."""
    if text == "auto":
        import os

        text = f"{os.environ.get('RANK', '0')}/{os.environ.get('WORLD_SIZE', '1')}"
    try:
        i, n = (int(x) for x in text.split("/"))
    except ValueError:
        raise ConfigError(f"shard {quote(text, 80)} is not i/n", fix="write e.g. --shard 0/4") from None
    if not 0 <= i < n:
        raise ConfigError(f"shard {quote(text, 80)} needs 0 <= i < n", fix="shards are numbered from 0")
    return i, n


def check_spec(spec: RunSpec) -> RunSpec:
    """Check a run's settings before anything is loaded: variant, condition, seed, batch size, limit, shard.

    Raises:
        ConfigError: an unknown variant or condition, or a number out of its range (seed in ``[0, MAX_SEED]``,
            batch size in ``[1, MAX_BATCH_SIZE]``, limit in ``[0, MAX_LIMIT]``).
    """
    from ..values import parse_int

    check_variant(spec.variant)
    check_condition(spec.condition)
    parse_int("--seed", spec.seed, 0, MAX_SEED)
    parse_int("--batch-size", spec.batch_size, 1, MAX_BATCH_SIZE)
    if spec.limit is not None:
        parse_int("--limit", spec.limit, 0, MAX_LIMIT)
    parse_shard(f"{spec.shard[0]}/{spec.shard[1]}")
    return spec


def limit_threads(n: int) -> None:
    """Use at most ``n`` threads for CPU inference: torch's intra-op threads (when torch is installed) and the
    BLAS/OpenMP pools (through ``threadpoolctl`` when installed; ``OMP_NUM_THREADS`` and its kin for libraries
    loaded later). Harmless without torch.

    Raises:
        ConfigError: ``n`` is not an integer in ``[1, 4096]``.
    """
    import importlib.util
    import os

    from ..values import parse_int

    n = parse_int("--threads", n, 1, 4096)
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
        os.environ[var] = str(n)
    if importlib.util.find_spec("threadpoolctl") is not None:
        import threadpoolctl

        threadpoolctl.threadpool_limits(n)
    if importlib.util.find_spec("torch") is not None:
        import torch

        torch.set_num_threads(n)


def shard_range(n_samples: int, shard: tuple[int, int]) -> range:
    """The sample indices of shard ``(i, n)``: the contiguous slice ``[N i / n, N (i + 1) / n)``."""
    i, n = shard
    return range(n_samples * i // n, n_samples * (i + 1) // n)


@dataclass
class RunSpec:
    """What to run: the data, the prompt variant and condition, the seed, batching and sharding.

    ``predictor_options`` are the predictor's constructor options; they are recorded, as canonical JSON, in
    the predictions' ``spvtp.predictor_options`` metadata.
    """

    data_root: str
    manifest: Any
    variant: str = "vision_bbox_and_bbox"
    condition: str = DEFAULT_CONDITION
    seed: int = 0
    batch_size: int = 32
    limit: int | None = None
    shard: tuple[int, int] = (0, 1)
    cache_dir: str | None = None
    config: SampleConfig | None = None
    predictor_options: dict[str, Any] = field(default_factory=dict)


class BatchBuilder:
    """Builds ``SampleBatch`` objects for one dataset, prompt variant and condition."""

    def __init__(self, ds: EgoSPTDataset, protocol_id: str, variant: str, condition: str, seed: int,
                 source_first_frame: bool = False) -> None:
        self.ds = ds
        self.variant = check_variant(variant)
        self.condition = check_condition(condition)
        boxes = {str(e.key): e.annotation.normalised() for e in ds.episodes}
        self.conditioner = PromptConditioner(boxes, protocol_id, seed)
        self.source_first_frame = source_first_frame
        self.first_frames = FirstFrames(ds, self.variant, keep_source=source_first_frame)
        self._state_cache: dict[int, np.ndarray] = {}

    def batch(self, indices: list[int]) -> SampleBatch:
        ds = self.ds
        ids, firsts, currents, hists, prompts, sources, states = [], [], [], [], [], [], []
        for i in indices:
            ref = ds.samples[i]
            ep = ds.episodes[ref.episode]
            t0, _, hist = ds.actions(ref.episode)
            p = self.conditioner.prompts(self.condition, ref.sample_id, str(ep.key))
            first, src = self.first_frames.get(ref.episode, p)  # the intervened prompt is what gets drawn
            ids.append(ref.sample_id)
            firsts.append(first)
            currents.append(ds.episode_frames(ref.episode)[ref.t])
            hists.append(hist[ref.t - int(t0[0])])
            prompts.append(p)
            sources.append(src)
            states.append(self._states(ref.episode)[ref.t])
        po, pt, mask = coordinate_prompts(self.variant, prompts)
        # One array per sample at its own video's size: padding to the batch's largest would make a sample's
        # array depend on the batch it is in.
        source = [s for s in sources if s is not None] if self.source_first_frame else None
        return SampleBatch(
            sample_ids=ids, variant=self.variant, first_frame=np.stack(firsts), current_frame=np.stack(currents),
            history=np.stack(hists).astype(np.float32), prompt_object=po, prompt_target=pt, prompt_mask=mask,
            condition=self.condition, first_frame_source=source, state=np.stack(states),
        )

    def _states(self, ep_i: int) -> np.ndarray:
        """(M, 10) float64 states of episode ``ep_i``'s strided steps (``SampleBatch.state``), kept for its samples."""
        if ep_i not in self._state_cache:
            ep = self.ds.episodes[ep_i]
            self._state_cache = {ep_i: episode_states(ep.strided_poses, ep.strided_gripper_m)}
        return self._state_cache[ep_i]


def open_validation(spec: RunSpec) -> tuple[Any, dict[str, Any]]:
    """The validation dataset (with frames) and the protocol it defines (``{"protocol_id": ...}``; the id comes
    from the source data, so no target is computed)."""
    from ..data.dataset import EgoSPTDataset

    ds = EgoSPTDataset(spec.data_root, manifest=spec.manifest, split="val", config=spec.config or SampleConfig(),
                       cache_dir=spec.cache_dir)
    return ds, {"protocol_id": dataset_protocol_id(ds)}


def make_context(spec: RunSpec, ds: EgoSPTDataset, protocol_id: str) -> PredictorContext:
    """The ``PredictorContext`` of a run (what ``setup`` receives)."""
    return PredictorContext(str(ds.root), ds.manifest, ds.config, protocol_id, seed=spec.seed, variant=spec.variant,
                            cache_dir=spec.cache_dir)


def iter_batches(indices: Sequence[int], batch_size: int) -> Iterator[list[int]]:
    for s in range(0, len(indices), batch_size):
        yield list(indices[s : s + batch_size])


def _notes(spec: RunSpec, n_samples: int, extra: dict[str, Any] | None = None) -> str:
    """The run's ``spvtp.notes``; ``extra`` is the predictor's ``run_notes`` (what it was trained on, say). A
    visual variant's notes carry the rendering rule's version (``prompts.RENDERING``), so files drawn under
    another rule can be told apart."""
    from ..submission import DRAWN_VARIANTS
    from .prompts import RENDERING

    drawn = {"rendering": RENDERING} if spec.variant in DRAWN_VARIANTS else {}
    return json.dumps({**(extra or {}), **drawn, "variant": spec.variant, "condition": spec.condition,
                       "seed": spec.seed, "n_samples": n_samples}, sort_keys=True, default=str)


def _check_options(options: dict[str, Any]) -> dict[str, Any]:
    from ..io import canonical_json

    try:
        return dict(json.loads(canonical_json(dict(options))))  # as a resumed run reads them back from run.json
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"predictor options are not JSON values ({exc})",
                          fix="pass numbers, strings, booleans, lists or dicts as predictor options") from None


def _run_keys() -> tuple[bytes, ...]:
    from ..submission import META_MODEL, META_NOTES, META_PREDICTOR_OPTIONS, META_PROTOCOL, META_TOOL, META_VARIANT

    return tuple(k.encode() for k in (META_PROTOCOL, META_MODEL, META_TOOL, META_NOTES, META_VARIANT,
                                      META_PREDICTOR_OPTIONS))


def _spvtp_meta(meta: dict[bytes, bytes] | None) -> dict[bytes, bytes | None]:
    """The schema metadata that identifies the run that wrote a file (protocol, model, version, settings)."""
    return {k: (meta or {}).get(k) for k in _run_keys()}


def _expected_metadata(protocol_id: str, model: str, notes: str, variant: str,
                       options: dict[str, Any]) -> dict[bytes, bytes | None]:
    """What ``_spvtp_meta`` reads from every part and shard file this run writes."""
    from .. import __version__
    from ..io import canonical_json

    values = (protocol_id, model, __version__, notes, variant, canonical_json(options).decode("utf-8"))
    return dict(zip(_run_keys(), (v.encode("utf-8") for v in values)))


def _identity(meta: dict[bytes, bytes | None]) -> dict[bytes, bytes | None]:
    """What makes two files the same run's predictions: every run key but the tool version (its notes hold the
    condition, seed and sample count)."""
    from ..submission import META_TOOL

    return {k: v for k, v in meta.items() if k != META_TOOL.encode()}


def _describe_difference(found: dict[bytes, bytes | None], want: dict[bytes, bytes | None]) -> str:
    """``seed 0 there, 3 in this run; spvtp.model 'a' there, 'b' in this run`` for the run keys that differ
    (the notes by their fields: condition, seed, n_samples, variant ...)."""
    from ..submission import META_NOTES

    diff = []
    for k, v in want.items():
        old = found.get(k)
        if old == v:
            continue
        if k == META_NOTES.encode():
            a, b = _notes_dict(old), _notes_dict(v)
            if a is not None and b is not None:
                diff += [f"{name} {quote(a.get(name), 60)} there, {quote(b.get(name), 60)} in this run"
                         for name in sorted(set(a) | set(b)) if a.get(name) != b.get(name)]
                continue
        diff.append(f"{k.decode()} {_text(old, 60)} there, {_text(v, 60)} in this run")
    return "; ".join(diff[:6]) + (f"; {len(diff) - 6} more" if len(diff) > 6 else "")


def _notes_dict(raw: bytes | None) -> dict[str, Any] | None:
    """A file's ``spvtp.notes`` as a dict (None when absent or not a JSON object)."""
    from ..io import loads_json

    try:
        value = loads_json(raw) if raw else {}
    except ValueError:
        return None
    return value if isinstance(value, dict) else None


def check_run_output(predictor: Any, spec: RunSpec, out: str | Path, model: str,
                     prepared: tuple[Any, dict[str, Any]], overwrite: bool = False) -> None:
    """Check, before anything runs, that ``run_predictor(predictor, spec, out, model, ...)`` may write ``out``.

    For commands that run several conditions into one folder (``interventions``): every file is checked before
    the first condition runs.

    Raises:
        OutputError: as ``run_predictor`` would, before predicting anything.
    """
    from ..io import check_output_path, refuse_protected_output

    refuse_protected_output(out, "predictions")
    path = check_output_path(Path(out).expanduser(), folder=False)
    check_overwrite(path, _run_file_meta(predictor, spec, model, prepared)[2], overwrite)


def refuse_input_files(out: str | Path, inputs: Sequence[str | Path], what: str = "predictions") -> None:
    """Raise ``OutputError`` when ``out`` is (the same file as) one of ``inputs``: the run's own manifest, the
    predictor's source file, a checkpoint named in its options. ``--overwrite`` never lifts this (unlike
    ``io.refuse_output_over_inputs``, which every other command uses, the fix names the flag).

    Inputs that are not existing files are skipped.
    """
    from ..errors import OutputError

    o = Path(out).expanduser()
    if not o.exists():
        return
    for raw in inputs:
        p = Path(raw).expanduser()
        if os.path.isfile(p) and o.samefile(p):
            raise OutputError(f"refusing to write the {what} over an input of the run ({raw})", where=str(out),
                              fix="choose another --out (--overwrite never replaces an input)")


def run_input_files(manifest: str | Path, predictor_spec: str, predictor_args: Mapping[str, Any]) -> list[str]:
    """The files a ``predict`` run reads that an ``--out`` must never replace: the manifest, the predictor's
    ``path/to/file.py`` and every string option that names an existing file (a checkpoint, say)."""
    found = [str(manifest)]
    source = predictor_spec.rpartition(":")[0] if ":" in predictor_spec else predictor_spec
    found += [source] if source else []
    found += [v for v in predictor_args.values() if isinstance(v, str) and v]
    return [f for f in found if os.path.isfile(os.path.expanduser(f))]  # False, not an error, for any odd string


def _run_file_meta(predictor: Any, spec: RunSpec, model: str,
                   prepared: tuple[Any, dict[str, Any]]) -> tuple[int, str, dict[bytes, bytes | None]]:
    """(samples of the run, its ``spvtp.notes``, the run metadata of every file it writes)."""
    ds, protocol = prepared
    n = len(ds) if spec.limit is None else min(spec.limit, len(ds))
    notes = _notes(spec, n, predictor_attr(predictor, "run_notes"))
    options = _check_options(spec.predictor_options)
    return n, notes, _expected_metadata(protocol["protocol_id"], model, notes, spec.variant, options)


def check_overwrite(out: Path, file_meta: dict[bytes, bytes | None], overwrite: bool) -> None:
    """Refuse to replace an existing ``out`` that is not this run's own predictions (unless ``overwrite``).

    Raises:
        OutputError: ``out`` exists and is not a predictions file, or holds another run's predictions.
    """
    from ..errors import OutputError

    if overwrite or not out.exists():
        return
    fix = "choose another --out, or pass --overwrite to replace it"
    try:
        found = _read_meta(out)
    except Exception:
        raise OutputError("refusing to overwrite an existing file that is not a predictions file", where=str(out),
                          fix=fix) from None
    if _identity(found) != _identity(file_meta):
        raise OutputError(f"refusing to overwrite the predictions of another run "
                          f"({_describe_difference(_identity(found), _identity(file_meta))})", where=str(out), fix=fix)


def _read_meta(path: Path) -> dict[bytes, bytes | None]:
    import pyarrow.parquet as pq

    return _spvtp_meta(pq.read_schema(path).metadata)


def _readable(path: Path) -> bool:
    try:
        _read_meta(path)
        return True
    except Exception:
        return False


class _RankState:
    """The partial state of one rank (shard) of a run writing ``out``; see the module docstring."""

    def __init__(self, out: Path, shard: tuple[int, int]) -> None:
        self.out = out
        self.i, self.n = shard
        self.partial = out.parent / f"{out.name}.partial"
        self.dir = self.partial / f"shard-{self.i}-of-{self.n}"
        self.shard_file = self.partial / f"shard-{self.i}-of-{self.n}.parquet"
        self.shard_sizes: list[int] = []

    def part(self, k: int) -> Path:
        return self.dir / f"part-{k:05d}.parquet"

    def abandon_if_empty(self) -> None:
        """Remove this rank's state when it holds no finished part (a run refused before predicting anything),
        so that a rerun with other options is not blocked by a ``run.json`` that protects nothing."""
        import shutil

        if self.dir.is_dir() and not any(self.dir.glob("part-*.parquet")):
            shutil.rmtree(self.dir, ignore_errors=True)
            try:
                self.partial.rmdir()  # only when no other rank has state there
            except OSError:
                pass

    def shard_files(self) -> list[Path]:
        return [self.partial / f"shard-{j}-of-{self.n}.parquet" for j in range(self.n)]

    def _in_the_way(self, where: Path, why: str) -> ConfigError:
        return ConfigError(f"an unfinished run with other settings is in the way ({why})", where=str(where),
                           fix=f"delete {self.partial} or rerun with the same options to resume it")

    def open(self, run_meta: dict[str, Any], file_meta: dict[bytes, bytes | None], part_sizes: list[int],
             shard_sizes: list[int]) -> list[int]:
        """Create or check the state; returns the parts still to compute (none when the shard file exists).

        ``part_sizes`` are the rows of this rank's parts, ``shard_sizes`` those of every rank's shard file: a
        file with another number of rows is damaged (removed and recomputed), never accepted.

        Raises:
            ConfigError: state of a run with other settings (other options, or another shard count).
            SubmissionError: a damaged ``run.json``, part or shard file (removed, so the rerun recomputes it).
        """
        from ..io import atomic_write_text, ensure_dir

        ensure_dir(self.partial)
        for entry in sorted(self.partial.iterdir()):
            m = _SHARD_NAME.match(entry.name)
            if m and int(m.group(2)) != self.n:
                raise self._in_the_way(entry, f"it was split into {m.group(2)} shards, this run into {self.n}")
        self.shard_sizes = shard_sizes
        for f, size in zip(self.shard_files(), shard_sizes):
            if f.is_file():
                self._check_file(f, file_meta, size, "shard file", fatal=f == self.shard_file)
        if self.shard_file.is_file():
            return []
        ensure_dir(self.dir)
        meta_file = self.dir / "run.json"
        if meta_file.exists():
            try:
                found = json.loads(meta_file.read_text())
                if not isinstance(found, dict):
                    raise ValueError("not a JSON object")
            except (OSError, ValueError) as exc:
                meta_file.unlink(missing_ok=True)
                raise SubmissionError(f"the unfinished run's run.json is empty or damaged ({exc}); removed it",
                                      where=str(meta_file),
                                      fix="rerun the same command: finished parts are checked against their own "
                                          "metadata and kept, the rest is recomputed") from None
            if found != run_meta:
                raise self._in_the_way(meta_file, "its run.json differs")
        atomic_write_text(meta_file, json.dumps(run_meta, sort_keys=True))
        todo = []
        for k, size in enumerate(part_sizes):
            p = self.part(k)
            if p.exists():
                self._check_file(p, file_meta, size, "part file")
            else:
                todo.append(k)
        return todo

    def _check_file(self, path: Path, file_meta: dict[bytes, bytes | None], n_rows: int | None, what: str,
                    fatal: bool = True) -> None:
        """Refuse a file of another run; remove a damaged one and raise (``fatal``) or warn (another rank's)."""
        import pyarrow.parquet as pq

        try:
            md = pq.read_metadata(path)
            meta = _spvtp_meta(md.metadata)
            rows = md.num_rows
        except Exception as exc:  # any damage to the footer or the file
            if not path.exists():  # joined and removed by a rank finishing right now
                return
            self._damaged(path, f"damaged {what} of an unfinished run ({type(exc).__name__}: {exc}); removed it", fatal)
            return
        if meta != file_meta:
            raise self._in_the_way(path, f"its {what} was written by another model, protocol or setting")
        if n_rows is not None and rows != n_rows:
            self._damaged(path, f"damaged {what} of an unfinished run ({rows} rows, expected {n_rows}); removed it",
                          fatal)

    def _damaged(self, path: Path, what: str, fatal: bool = True) -> None:
        path.unlink(missing_ok=True)
        err = SubmissionError(what, where=str(path), fix=self._rerun_fix(path))
        if fatal:
            raise err
        log.warning(err.one_line())

    def _rerun_fix(self, path: Path) -> str:
        m = _SHARD_NAME.match(path.name)
        if m:  # a finished shard file, possibly another rank's
            return f"rerun shard {m.group(1)} (the same command with --shard {m.group(1)}/{self.n}): it recomputes it"
        return "rerun the same command: it recomputes that part and keeps the others"

    def finish(self, n_parts: int, empty: Any) -> Path:
        """Join this rank's parts (its shard file, or ``out`` when unsharded); returns the joined file or
        this rank's shard file when other shards are still running."""
        if not self.shard_file.is_file():
            dest = self.out if self.n == 1 else self.shard_file
            parts = [self.part(k) for k in range(n_parts)]
            if parts:
                merge_predictions(parts, dest, overwrite=True)
            else:
                empty(dest)
            shutil.rmtree(self.dir, ignore_errors=True)
            if self.n == 1:
                self._clean()
                return self.out
        return self.out if self.join() else self.shard_file

    def join(self) -> bool:
        """Join every shard into ``out`` if all are finished (True when ``out`` now holds them all)."""
        files = self.shard_files()
        if not all(f.is_file() for f in files):
            return False
        import pyarrow.parquet as pq

        try:
            footers = [pq.read_metadata(f) for f in files]
            metas = [_spvtp_meta(md.metadata) for md in footers]
        except FileNotFoundError:  # a rank finishing at the same time joined and cleaned up first
            return self.out.is_file()
        except Exception as exc:  # damaged since this rank started: remove it so its rank redoes it
            bad = next((f for f in files if f.is_file() and not _readable(f)), files[0])
            self._damaged(bad, f"damaged shard file ({type(exc).__name__}: {exc}); removed it", fatal=False)
            return False
        if any(m != metas[self.i] for m in metas):
            return False  # a shard of another run: its own rank refuses it and the user is told
        for f, md, size in zip(files, footers, self.shard_sizes):
            if md.num_rows != size:  # short or long since its rank checked it: never join an incomplete set
                self._damaged(f, f"damaged shard file ({md.num_rows} rows, expected {size}); removed it", fatal=False)
                return False
        try:
            merge_predictions(files, self.out, overwrite=True)
        except SubmissionError:
            if not all(f.is_file() for f in files):  # removed under our feet by a rank that joined first
                return self.out.is_file()
            raise
        for f in files:
            f.unlink(missing_ok=True)
        self._clean()
        return True

    def _clean(self) -> None:
        try:
            self.partial.rmdir()  # only when empty: other ranks' state stays
        except OSError:
            pass


def run_predictor(predictor: Any, spec: RunSpec, out: str | Path, model: str, progress: bool = True,
                  prepared: tuple[Any, dict[str, Any]] | None = None, overwrite: bool = False) -> Path:
    """Run ``predictor`` over the validation samples (or this shard's slice of them) and write ``out``.

    Follows the lifecycle of ``spvtp_bench.harness.api`` (``setup`` once per instance and context, ``reset``
    once per run) and checks every batch as ``validate`` does.

    Args:
        overwrite: replace an existing ``out`` that holds something else than this run's own predictions
            (without it such an ``out`` is refused before anything runs).

    Returns:
        ``out`` once it holds every sample: always without sharding, and for the rank that completes the set
        of shards; otherwise this rank's shard file ``<out>.partial/shard-<i>-of-<n>.parquet``.

    Raises:
        ConfigError: settings out of range (``check_spec``).
        OutputError: ``out`` lies in a ground-truth bundle or a data root, or would overwrite another file.
    """

    from ..io import check_output_path, refuse_protected_output

    check_spec(spec)
    options = _check_options(spec.predictor_options)
    refuse_protected_output(out, "predictions")
    out = check_output_path(Path(out).expanduser(), folder=False)
    prepared = prepared or open_validation(spec)
    ds, protocol = prepared
    pid = protocol["protocol_id"]
    horizon = ds.config.horizon
    n, notes, file_meta = _run_file_meta(predictor, spec, model, prepared)
    check_overwrite(out, file_meta, overwrite)
    mine = shard_range(n, spec.shard)
    parts = [list(mine[s : s + PART_SIZE]) for s in range(0, len(mine), PART_SIZE)]
    write_kw: dict[str, Any] = dict(protocol_id=pid, model=model, seed=spec.seed, condition=spec.condition, notes=notes,
                                    variant=spec.variant, predictor_options=options)
    state = _RankState(out, spec.shard)
    run_meta = {"protocol_id": pid, "model": model, "notes": notes, "part_size": PART_SIZE, "n": n,
                "shard": list(spec.shard), "variant": spec.variant, "predictor_options": options}
    todo = state.open(run_meta, file_meta, [len(p) for p in parts],
                      [len(shard_range(n, (j, spec.shard[1]))) for j in range(spec.shard[1])])
    try:
        _run_parts(predictor, spec, ds, pid, todo, parts, state, write_kw, horizon, progress)
    except BaseException:
        state.abandon_if_empty()
        raise
    return state.finish(len(parts), lambda dest: write_predictions(dest, [], np.zeros((0, horizon, 10)), **write_kw))


def _run_parts(predictor: Any, spec: RunSpec, ds: EgoSPTDataset, pid: str, todo: list[int], parts: list[list[int]],
               state: _RankState, write_kw: dict[str, Any], horizon: int, progress: bool) -> None:
    """Predict and write the parts ``todo`` of this rank (see :func:`run_predictor`)."""
    from tqdm import tqdm

    if todo:
        ds.prepare_frames(progress=progress, episodes={ds.samples[i].episode for k in todo for i in parts[k]})
        ensure_setup(predictor, make_context(spec, ds, pid))
        reset_predictor(predictor, spec.seed)
        builder = BatchBuilder(ds, pid, spec.variant, spec.condition, spec.seed,
                               bool(predictor_attr(predictor, "wants_source_first_frame", False)))
        total = sum(len(parts[k]) for k in todo)
        # Batches are built one ahead in a worker thread, so building overlaps predict() (which usually
        # releases the GIL: GPU work, I/O). Only the worker touches the builder and the frame source.
        plan = [(k, idx) for k in todo for idx in iter_batches(parts[k], spec.batch_size)]
        with tqdm(total=total, desc=f"predict {spec.condition}", unit="sample", disable=not progress) as bar, \
                ThreadPoolExecutor(max_workers=1) as pool:
            pending = pool.submit(builder.batch, plan[0][1])
            ids: list[str] = []
            chunks: list[np.ndarray] = []
            for j, (k, idx) in enumerate(plan):
                batch = pending.result()
                if j + 1 < len(plan):
                    pending = pool.submit(builder.batch, plan[j + 1][1])
                chunks.append(check_output(predict_batch(predictor, batch), batch, horizon))
                ids += batch.sample_ids
                bar.update(len(idx))
                if j + 1 == len(plan) or plan[j + 1][0] != k:  # part finished: write it
                    write_predictions(state.part(k), ids, np.concatenate(chunks), **write_kw)
                    ids, chunks = [], []


def _read_tables(inputs: Sequence[str | Path]) -> list[Any]:
    import pyarrow.parquet as pq

    tables = []
    for p in inputs:
        try:
            tables.append(pq.read_table(p))
        except FileNotFoundError:
            raise
        except Exception as exc:
            raise SubmissionError(f"cannot read ({type(exc).__name__}: {exc})", where=str(p),
                                  fix="rerun that shard") from None
    return tables


def merge_predictions(inputs: Sequence[str | Path], out: str | Path, overwrite: bool = False) -> Path:
    """Join predictions files of one run (shards or parts, empty ones included) into ``out``, sorted by id.

    Args:
        overwrite: replace an existing ``out`` that holds another run's predictions (or another file).

    Raises:
        SubmissionError: unreadable files, files of different runs (protocol, model, variant, predictor
            options, seed or condition), different columns (a ``seed`` column in some files only), or a
            sample in two files.
        OutputError: ``out`` is one of the inputs, lies in a ground-truth bundle or a data root, would replace
            another file (without ``overwrite``), or cannot be written.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    from ..errors import OutputError
    from ..io import atomic_path, check_output_path, refuse_protected_output
    from ..submission import META_MODEL, META_PREDICTOR_OPTIONS, META_PROTOCOL, META_VARIANT

    if not inputs:
        raise SubmissionError("nothing to merge", fix="pass the shard files")
    refuse_protected_output(out, "merged predictions")
    out = check_output_path(Path(out).expanduser(), folder=False)
    for p in inputs:
        if out.exists() and Path(p).expanduser().exists() and out.samefile(Path(p).expanduser()):
            raise OutputError("refusing to write the merged file over one of its inputs", where=str(out),
                              fix="choose an --out that is not one of the files being merged")
    try:
        tables = _read_tables(inputs)
    except FileNotFoundError as exc:
        raise SubmissionError("file not found", where=str(exc.filename), fix="pass existing shard files") from None
    _check_one_seed_and_condition(inputs, tables)
    keys_meta = (META_PROTOCOL, META_MODEL, META_VARIANT, META_PREDICTOR_OPTIONS)
    runs = [tuple((t.schema.metadata or {}).get(k.encode()) for k in keys_meta) for t in tables]
    for p, run in zip(inputs, runs):
        if run != runs[0]:
            diff = [f"{k} {_text(a, 80)} vs {_text(b, 80)}"
                    for k, a, b in zip(keys_meta, runs[0], run) if a != b]
            raise SubmissionError(f"files of different runs: {'; '.join(diff)} (first file {inputs[0]})", where=str(p),
                                  fix="merge the shards of one run only")
    columns = [sorted(t.column_names) for t in tables]
    for p, cols in zip(inputs, columns):
        if cols != columns[0]:
            only = sorted(set(cols) ^ set(columns[0]))
            raise SubmissionError(f"columns differ from the first file's ({inputs[0]}): {', '.join(only)} in one only",
                                  where=str(p), fix="write the same columns in every file (a seed in all or none)")
    try:
        table = pa.concat_tables([t.select(columns[0]) for t in tables])
    except pa.ArrowInvalid as exc:
        raise SubmissionError(f"column types differ between the files ({exc})", where=str(inputs[0]),
                              fix="write every file with spvtp_bench.submission.write_predictions") from None
    keys = [c for c in ("condition", "seed") if c in table.column_names] + ["sample_id"]
    if table.num_rows:
        dup = table.group_by(keys).aggregate([([], "count_all")])
        if max(dup.column("count_all").to_pylist()) > 1:
            raise SubmissionError("the same sample appears in more than one file", where=str(inputs[0]),
                                  fix="merge each shard once")
    order = [c for c in ("sample_id", "actions", "seed", "condition") if c in table.column_names]
    order += [c for c in table.column_names if c not in order]
    table = table.sort_by([(k, "ascending") for k in keys]).select(order).combine_chunks()
    table = table.replace_schema_metadata(tables[0].schema.metadata)
    if not overwrite:
        check_overwrite(out, _spvtp_meta(tables[0].schema.metadata), False)
    with atomic_path(out, suffix=".parquet") as tmp:
        pq.write_table(table, tmp)
    return out


def _run_values(table: Any, column: str, note: str) -> set[str]:
    """The values of ``column`` in a predictions table (its rows), else the one its ``spvtp.notes`` names."""
    from ..submission import META_NOTES

    if column in table.column_names:
        return {str(v) for v in table.column(column).unique().to_pylist()}
    value = (_notes_dict((table.schema.metadata or {}).get(META_NOTES.encode())) or {}).get(note)
    return set() if value is None else {str(value)}


def _check_one_seed_and_condition(inputs: Sequence[str | Path], tables: list[Any]) -> None:
    """Refuse files of different seeds or conditions: they are different runs, and the joined file's metadata
    (``spvtp.notes``) could only name one of them."""
    for column in ("seed", "condition"):
        found = [_run_values(t, column, column) for t in tables]
        if len(set().union(*found)) > 1:
            where = [f"{'/'.join(sorted(v)[:3]) or '?'} in {Path(p).name}" for p, v in zip(inputs, found)]
            shown = ", ".join(where[:4]) + (f", ... ({len(where) - 4} more files)" if len(where) > 4 else "")
            raise SubmissionError(f"files of different {column}s ({shown}): merge joins the shards of one run",
                                  where=str(inputs[0]),
                                  fix=f"merge each {column}'s shards separately; score takes several files side by "
                                      "side (spvtp-bench score A.parquet B.parquet)")


def _text(v: bytes | None, limit: int = 200) -> str:
    """A metadata value for a message: ``(none)`` or its quoted text, cut to ``limit`` characters."""
    return "(none)" if v is None else quote(v.decode("utf-8", "replace"), limit)
