"""What decides the bits of a computation that is not exactly rounded: the library versions, the CPU's vector
unit and the thread counts.

Synthetic data, manifests, ground truth, scoring and the bootstrap are byte-identical on any machine (their
arithmetic is exactly rounded or integer). Training, the frozen encoder's feature cache and the predictions of
learned models are float32 reductions whose order depends on the intra-op thread count and on the kernels torch
picks for the CPU (AVX2, AVX512, ...): they are bit-identical only where these conditions are the same.
``conditions`` writes them down, so a training run's record says what it needs to be repeated bit for bit.
"""

from __future__ import annotations

import importlib.metadata
import platform
from typing import Any

#: the packages whose versions are recorded when installed
PACKAGES = ("numpy", "torch", "timm", "accelerate", "diffusers", "safetensors", "lerobot")


def package_versions() -> dict[str, str]:
    """Installed version of each of ``PACKAGES`` (the absent ones left out)."""
    out = {}
    for name in PACKAGES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            continue
    return out


def cpu_capability() -> str:
    """The vector unit torch's CPU kernels use (``DEFAULT``, ``AVX2``, ``AVX512``, ...), or ``unknown``."""
    try:
        import torch

        return str(torch.backends.cpu.get_cpu_capability())
    except Exception:  # torch absent or too old to say
        return "unknown"


def conditions(device: str = "cpu", **threads: int | None) -> dict[str, Any]:
    """The record of what decides a run's bits: versions, platform, CPU capability, device and the given thread
    counts (e.g. ``train=1, features=1``; None for torch's default, the core count)."""
    return {"python": platform.python_version(), "machine": platform.machine(), "packages": package_versions(),
            "cpu_capability": cpu_capability(), "device": device,
            "threads": {k: v for k, v in sorted(threads.items())}}


def differences(a: dict[str, Any], b: dict[str, Any], prefix: str = "") -> list[str]:
    """The dotted keys where two ``conditions`` records differ (``packages.torch``, ``threads.train``...)."""
    out = []
    for k in sorted(set(a) | set(b)):
        va, vb = a.get(k), b.get(k)
        if isinstance(va, dict) and isinstance(vb, dict):
            out += differences(va, vb, f"{prefix}{k}.")
        elif va != vb:
            out.append(f"{prefix}{k}")
    return out
