"""An outside lab's split, written from `protocols/egospt-format.md` ("Split manifest") alone.

Nothing here imports the project's split code: the steps below follow the spec's numbered text, and must
reproduce the frozen manifests (their episode lists are the input, the whole manifest and its hash the output).
If this test fails, either the spec or the code moved: make them agree again (and never move the frozen files).
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest

PROTOCOLS = Path(__file__).resolve().parents[1] / "protocols"


def stable_int(*parts: object) -> int:
    """Step 2: join str(part) with U+001F, UTF-8, sha256, first 8 bytes little endian."""
    return int.from_bytes(hashlib.sha256("\x1f".join(str(p) for p in parts).encode("utf-8")).digest()[:8], "little")


def canonical(obj: object) -> bytes:
    """Step 6."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False).encode("utf-8")


def split_from_spec(keys: list[str], seed: int, val_ratio: float) -> dict:
    triples = sorted(tuple(k.split("/")) for k in keys)
    val_tasks: dict[str, set[str]] = {}
    for scene in sorted({s for s, _, _ in triples}):
        tasks = sorted({t for s, t, _ in triples if s == scene})  # step 1
        n = len(tasks)
        assert n >= 2
        rng = np.random.default_rng(np.random.SeedSequence([seed, stable_int("scene", scene) % 2**63]))  # 2, 3
        order = [tasks[i] for i in rng.permutation(n)]
        n_val = min(max(math.floor(val_ratio * n + 1e-9), 1), n - 1)  # step 4
        val_tasks[scene] = set(order[:n_val])
    splits: dict[str, list[tuple[str, ...]]] = {"train": [], "val": []}
    for s, t, e in triples:
        splits["val" if t in val_tasks[s] else "train"].append((s, t, e))

    def section(ts: list[tuple[str, ...]]) -> dict:  # step 5
        return {"episodes": ["/".join(k) for k in ts], "scenes": sorted({k[0] for k in ts}),
                "tasks": {sc: sorted({k[1] for k in ts if k[0] == sc}) for sc in sorted({k[0] for k in ts})},
                "paths": {"/".join(k): f"{k[0]}/{k[1]}/recording_output_processed/{k[2]}" for k in ts}}

    content = {"format": "spvtp-split-manifest", "version": 1,
               "params": {"seed": seed, "val_ratio": float(val_ratio), "rule": "scene-task, v2"},
               "n_episodes": {"train": len(splits["train"]), "val": len(splits["val"])},
               "train": section(splits["train"]), "val": section(splits["val"])}
    content["sha256"] = hashlib.sha256(canonical(content)).hexdigest()  # step 6
    return content


@pytest.mark.parametrize("scale", ["tiny", "small", "full"])
def test_spec_reproduces_the_frozen_manifest(scale: str) -> None:
    frozen = json.loads((PROTOCOLS / f"synthetic-{scale}" / "split_manifest.json").read_text())
    keys = frozen["train"]["episodes"] + frozen["val"]["episodes"]
    ours = split_from_spec(keys, frozen["params"]["seed"], frozen["params"]["val_ratio"])
    assert ours["val"]["episodes"] == frozen["val"]["episodes"]
    assert ours == {k: v for k, v in frozen.items() if k != "created_with"}


def test_the_spec_names_the_rules_this_test_follows() -> None:
    """The text this implementation was written from is still the spec's."""
    text = (PROTOCOLS / "egospt-format.md").read_text()
    for phrase in ('"\\x1f"', "little-endian", "rng.permutation(n_tasks)", "floor(val_ratio * n_tasks + 1e-9)",
                   'b"scene\\x1fscene1"', "separators=(\",\", \":\")", "(scene, task, episode)"):
        assert phrase in text, phrase
    assert "floor(val_ratio * n_tasks + 0.5)`:" not in text  # the v1 rule is mentioned only as history
