"""Run a predictor over the validation samples and write the predictions contract.

Samples (in dataset order) are cut into fixed parts of ``PART_SIZE`` samples; batches never cross a part.
Each finished part is written atomically into ``<out>.partial/``; a rerun skips finished parts (resume), and
``--shard i/n`` takes parts ``i, i+n, ...`` so several processes or GPUs split one run (``merge`` joins them).
The final file holds the rows sorted by sample id, so a resumed, sharded-and-merged or straight run of a
deterministic predictor gives the same bytes.
"""

from __future__ import annotations

import collections
import json
import shutil
from collections.abc import Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..data.config import SampleConfig
from ..errors import ConfigError, SubmissionError
from ..submission import DEFAULT_CONDITION, gt_content, write_predictions
from .api import PredictorContext, SampleBatch, check_output
from .prompts import PromptConditioner, Prompts, check_condition, check_variant, coordinate_prompts, rendered_roles

PART_SIZE = 512


def parse_shard(text: str) -> tuple[int, int]:
    """``"i/n"`` -> (i, n) with 0 <= i < n; ``"auto"`` reads ``RANK``/``WORLD_SIZE`` (as set by
    ``accelerate launch`` or ``torchrun``), defaulting to 0/1."""
    if text == "auto":
        import os

        text = f"{os.environ.get('RANK', '0')}/{os.environ.get('WORLD_SIZE', '1')}"
    try:
        i, n = (int(x) for x in text.split("/"))
    except ValueError:
        raise ConfigError(f"shard {text!r} is not i/n", fix="write e.g. --shard 0/4") from None
    if not 0 <= i < n:
        raise ConfigError(f"shard {text!r} needs 0 <= i < n", fix="shards are numbered from 0")
    return i, n


@dataclass
class RunSpec:
    """What to run: the data, the prompt variant and condition, the seed and batching."""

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


class BatchBuilder:
    """Builds ``SampleBatch`` objects for one dataset, prompt variant and condition."""

    def __init__(self, ds: Any, protocol_id: str, variant: str, condition: str, seed: int,
                 source_first_frame: bool = False) -> None:
        self.ds = ds
        self.variant = check_variant(variant)
        self.condition = check_condition(condition)
        boxes = {str(e.key): e.annotation.normalised() for e in ds.episodes}
        self.conditioner = PromptConditioner(boxes, protocol_id, seed)  # type: ignore[arg-type]
        self.source_first_frame = source_first_frame
        self._source: collections.OrderedDict[int, np.ndarray] = collections.OrderedDict()
        self._rendered: collections.OrderedDict[tuple[Any, ...], tuple[np.ndarray, np.ndarray]] = collections.OrderedDict()

    def _source_frame(self, ep_i: int) -> np.ndarray:
        from ..data.dataset import EpisodeReader

        hit = self._source.get(ep_i)
        if hit is None:
            hit = EpisodeReader(self.ds.episodes[ep_i], self.ds.config).first_frame_source_resolution()
            self._source[ep_i] = hit
            while len(self._source) > 8:
                self._source.popitem(last=False)
        return hit

    def _first(self, ep_i: int, p: Prompts) -> tuple[np.ndarray, np.ndarray | None]:
        from ..data.video import resize_rgb
        from .prompts import render_boxes

        roles = rendered_roles(self.variant, p)
        if roles is None:
            model = np.asarray(self.ds.episode_frames(ep_i)[0])
            return model, (self._source_frame(ep_i) if self.source_first_frame else None)
        key = (ep_i, roles)
        hit = self._rendered.get(key)
        if hit is None:
            src = render_boxes(self._source_frame(ep_i), *roles)
            hit = (resize_rgb(src, self.ds.config.image_size, self.ds.config.resize), src)
            self._rendered[key] = hit
            while len(self._rendered) > 256:
                self._rendered.popitem(last=False)
        return hit[0], (hit[1] if self.source_first_frame else None)

    def batch(self, indices: list[int]) -> SampleBatch:
        ds = self.ds
        ids, firsts, currents, hists, prompts, sources = [], [], [], [], [], []
        for i in indices:
            ref = ds.samples[i]
            ep = ds.episodes[ref.episode]
            t0, _, hist = ds.actions(ref.episode)
            p = self.conditioner.prompts(self.condition, ref.sample_id, str(ep.key))
            first, src = self._first(ref.episode, p)
            ids.append(ref.sample_id)
            firsts.append(first)
            currents.append(ds.episode_frames(ref.episode)[ref.t])
            hists.append(hist[ref.t - int(t0[0])])
            prompts.append(p)
            sources.append(src)
        po, pt, mask = coordinate_prompts(self.variant, prompts)
        source = None
        if self.source_first_frame:
            srcs = [s for s in sources if s is not None]
            h = max(s.shape[0] for s in srcs)
            w = max(s.shape[1] for s in srcs)
            source = np.zeros((len(srcs), h, w, 3), np.uint8)
            for j, s in enumerate(srcs):
                source[j, : s.shape[0], : s.shape[1]] = s
        return SampleBatch(
            sample_ids=ids, variant=self.variant, first_frame=np.stack(firsts), current_frame=np.stack(currents),
            history=np.stack(hists).astype(np.float32), prompt_object=po, prompt_target=pt, prompt_mask=mask,
            condition=self.condition, first_frame_source=source,
        )


def open_validation(spec: RunSpec) -> tuple[Any, dict[str, Any]]:
    """The validation dataset (with frames) and the protocol it defines."""
    from ..data.dataset import EgoSPTDataset

    ds = EgoSPTDataset(spec.data_root, manifest=spec.manifest, split="val", config=spec.config or SampleConfig(),
                       cache_dir=spec.cache_dir)
    return ds, gt_content(ds)["protocol"]


def iter_batches(indices: list[int], batch_size: int) -> Iterator[list[int]]:
    for s in range(0, len(indices), batch_size):
        yield indices[s : s + batch_size]


def _notes(spec: RunSpec) -> str:
    return json.dumps({"variant": spec.variant, "condition": spec.condition, "seed": spec.seed}, sort_keys=True)


def run_predictor(predictor: Any, spec: RunSpec, out: str | Path, model: str, progress: bool = True,
                  prepared: tuple[Any, dict[str, Any]] | None = None) -> Path:
    """Run ``predictor`` and write ``out`` (or, for a shard, ``out`` holding that shard's rows)."""
    from tqdm import tqdm

    check_variant(spec.variant)
    check_condition(spec.condition)
    if spec.batch_size < 1:
        raise ConfigError(f"batch size must be >= 1, got {spec.batch_size}", fix="pass --batch-size 32")
    ds, protocol = prepared or open_validation(spec)
    pid = protocol["protocol_id"]
    n = len(ds) if spec.limit is None else min(spec.limit, len(ds))
    parts = [list(range(s, min(s + PART_SIZE, n))) for s in range(0, n, PART_SIZE)]
    i_shard, n_shard = spec.shard
    mine = [k for k in range(len(parts)) if k % n_shard == i_shard]
    out = Path(out)
    partial = out.parent / f"{out.name}.partial"
    partial.mkdir(parents=True, exist_ok=True)
    notes = _notes(spec)
    meta_file = partial / "run.json"
    run_meta = {"protocol_id": pid, "model": model, "notes": notes, "part_size": PART_SIZE, "n": n}
    if meta_file.exists() and json.loads(meta_file.read_text()) != run_meta:
        raise ConfigError("an unfinished run with other settings is in the way", where=str(partial),
                          fix="delete that folder or rerun with the same options to resume it")
    meta_file.write_text(json.dumps(run_meta, sort_keys=True))
    todo = [k for k in mine if not (partial / f"part-{k:05d}.parquet").exists()]
    if todo:
        ds.prepare_frames(progress=progress)
        if hasattr(predictor, "setup"):
            predictor.setup(PredictorContext(str(spec.data_root), ds.manifest, ds.config, pid))
        if hasattr(predictor, "reset"):
            predictor.reset(spec.seed)
        builder = BatchBuilder(ds, pid, spec.variant, spec.condition, spec.seed,
                               bool(getattr(predictor, "wants_source_first_frame", False)))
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
                chunks.append(check_output(predictor.predict(batch), batch, ds.config.horizon))
                ids += batch.sample_ids
                bar.update(len(idx))
                if j + 1 == len(plan) or plan[j + 1][0] != k:  # part finished: write it
                    write_predictions(partial / f"part-{k:05d}.parquet", ids, np.concatenate(chunks), pid, model,
                                      seed=spec.seed, condition=spec.condition, notes=notes)
                    ids, chunks = [], []
    files = [partial / f"part-{k:05d}.parquet" for k in mine]
    merge_predictions(files, out)
    shutil.rmtree(partial)
    return out


def merge_predictions(inputs: Sequence[str | Path], out: str | Path) -> Path:
    """Join predictions files of one model and protocol (shards or parts) into ``out``, sorted by id."""
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    from ..io import atomic_path

    if not inputs:
        raise SubmissionError("nothing to merge", fix="pass the shard files")
    tables = []
    metas = set()
    for p in inputs:
        try:
            t = pq.read_table(p)
        except Exception as exc:
            raise SubmissionError(f"cannot read ({exc})", where=str(p), fix="rerun that shard") from None
        meta = t.schema.metadata or {}
        metas.add((meta.get(b"spvtp.protocol_id"), meta.get(b"spvtp.model")))
        tables.append(t)
    if len(metas) != 1:
        raise SubmissionError("files disagree on protocol id or model", where=str(inputs[0]),
                              fix="merge shards of one run only")
    table = pa.concat_tables(tables)
    keys = [c for c in ("condition", "seed") if c in table.column_names] + ["sample_id"]
    dup = table.group_by(keys).aggregate([([], "count_all")])
    if pc.max(dup.column("count_all")).as_py() > 1:
        raise SubmissionError("the same sample appears in more than one file", where=str(inputs[0]),
                              fix="merge each shard once")
    table = table.sort_by([(k, "ascending") for k in keys]).combine_chunks()
    table = table.replace_schema_metadata(tables[0].schema.metadata)
    with atomic_path(out, suffix=".parquet") as tmp:
        pq.write_table(table, tmp)
    return Path(out)
