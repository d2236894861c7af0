"""The split manifest file: its format, its hash, and reading and writing it (the split rule that fills it is
``spvtp_bench.protocol``).

The manifest is JSON. Its ``sha256`` is taken over the canonical JSON (sorted keys, no whitespace) of every
field except ``sha256`` and ``created_with``; loading verifies it and refuses any episode in both splits.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import ManifestError, OutputError
from ..io import atomic_write_json, canonical_json, check_output_path, refuse_protected_output, sha256_bytes

MANIFEST_FORMAT = "spvtp-split-manifest"
MANIFEST_VERSION = 1
UNHASHED_FIELDS = ("sha256", "created_with")


@dataclass(frozen=True)
class SplitManifest:
    """A frozen, hashed train/validation split."""

    content: dict[str, Any]

    @property
    def sha256(self) -> str:
        return str(self.content["sha256"])

    @property
    def params(self) -> dict[str, Any]:
        return dict(self.content["params"])

    def keys(self, split: str) -> list[str]:
        """Episode keys of ``"train"``, ``"val"`` or ``"all"``."""
        if split == "all":
            return sorted(self.content["train"]["episodes"] + self.content["val"]["episodes"])
        return list(self.content[split]["episodes"])

    def split_of(self) -> dict[str, str]:
        """Episode key -> ``"train"`` / ``"val"``."""
        return {k: s for s in ("train", "val") for k in self.content[s]["episodes"]}


def _hash_content(content: dict[str, Any]) -> str:
    return sha256_bytes(canonical_json({k: v for k, v in content.items() if k not in UNHASHED_FIELDS}))


def verify_manifest(content: dict[str, Any], where: str) -> SplitManifest:
    """Check format, hash and disjointness; return the manifest."""
    if not isinstance(content, dict) or content.get("format") != MANIFEST_FORMAT:
        raise ManifestError("not a split manifest (format field missing or wrong)", where=where,
                            fix="create one with `spvtp-bench split DATA_ROOT --out split_manifest.json`")
    for field in ("sha256", "params", "train", "val"):
        if field not in content:
            raise ManifestError(f"manifest lacks the {field!r} field", where=where, fix="regenerate the manifest")
    actual = _hash_content(content)
    if actual != content["sha256"]:
        raise ManifestError(
            f"manifest hash mismatch: recorded {str(content['sha256'])[:12]}..., content hashes to {actual[:12]}...",
            where=where,
            fix="the manifest was edited; regenerate it with `spvtp-bench split` instead of editing it",
        )
    both = sorted(set(content["train"]["episodes"]) & set(content["val"]["episodes"]))
    if both:
        raise ManifestError(f"{len(both)} episode(s) in both splits, first {both[0]}", where=where,
                            fix="regenerate the manifest with `spvtp-bench split`")
    return SplitManifest(content)


def load_manifest(path: str | Path) -> SplitManifest:
    """Read and verify ``split_manifest.json``."""
    p = Path(path)
    if not p.is_file():
        raise ManifestError("manifest file not found", where=str(p),
                            fix="create one with `spvtp-bench split DATA_ROOT --out split_manifest.json`")
    try:
        content = json.loads(p.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ManifestError(f"not valid JSON ({exc})", where=str(p), fix="regenerate the manifest") from None
    return verify_manifest(content, str(p))


def _describe_file(p: Path) -> str:
    """What an existing non-manifest file looks like, for the refusal message."""
    try:
        with open(p, "rb") as fh:
            head = fh.read(4)
    except OSError:
        return "a file that cannot be read"
    if head == b"PAR1":
        return "a parquet file"
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return "a file that is not JSON"
    if isinstance(doc, dict) and "gt_sha256" in doc and "protocol_id" in doc:
        return "a ground-truth protocol.json"
    return "a JSON file that is not a split manifest"


def check_manifest_output(path: str | Path) -> Path:
    """Check, before the scan, that ``split`` may write its manifest to ``path``.

    An existing file is replaced only when it is a split manifest (its ``format`` field says so; an edited one,
    whose hash no longer matches, may be regenerated in place).

    Raises:
        OutputError: ``path`` lies in a ground-truth bundle or an EgoSPT data root, is an existing file that is
            not a split manifest, or cannot be written.
    """
    refuse_protected_output(path, "split manifest")
    p = check_output_path(path, folder=False)
    if p.exists():
        try:
            content = json.loads(p.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            content = None
        if not (isinstance(content, dict) and content.get("format") == MANIFEST_FORMAT):
            raise OutputError(f"refusing to overwrite an existing file that is not a split manifest "
                              f"({_describe_file(p)})", where=str(p),
                              fix="choose another --out path (a new file, or an existing split manifest)")
    return p


def write_manifest(manifest: SplitManifest, path: str | Path) -> None:
    """Write the manifest atomically; refused over a file that is not a split manifest (``check_manifest_output``)."""
    check_manifest_output(path)
    atomic_write_json(path, manifest.content)
