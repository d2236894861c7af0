"""Synthesis benchmark: ``synth --scale small`` with the current generator against the previous one, in one run.

Usage: python benchmarks/bench_synth.py [--scale small] [--episodes N | --full] [--seed 0] [--workers 1] [--before REV]

The previous generator is read from git (``git show REV:spvtp_bench/synth/*.py``; by default the last commit before
the speed-up of issue 24) into a temporary package ``spvtp_bench._synth_before`` that shares the rest of
spvtp_bench, so both generators encode and store with the same PyAV and zarr.

By default a fixed subset is timed: ``--episodes`` episodes (12) spread evenly over the scale's plan, each written by
both generators as ``generate`` writes it (``generator._write_one``: render, encode the mp4, write the zarr arrays),
the two taking turns to go first so that a change in the machine's load falls on both alike. ``--full`` times
``generate`` on the whole scale instead, one generator after the other (``--workers`` processes each).

Prints episodes/s of each generator (wall clock and CPU time) and the ratio (goal >= 2), and checks that every file
written and every annotation and truth entry is byte-identical (exit status 1 if not).
"""

from __future__ import annotations

import argparse
import hashlib
import importlib
import importlib.util
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import ModuleType

import numpy as np

#: the last commit whose synth package is the generator before the speed-up (generator version 4)
BEFORE_REV = "0d3921fad9c16d34e28d66f2e456a9f12682a9f0"
REPO = Path(__file__).resolve().parents[1]


def load_before(rev: str, into: Path) -> ModuleType:
    """The ``spvtp_bench/synth`` package of git revision ``rev`` as ``spvtp_bench._synth_before``; its generator."""
    git = ["git", "-C", str(REPO)]
    names = subprocess.run([*git, "ls-tree", "--name-only", rev, "spvtp_bench/synth/"], capture_output=True,
                           text=True, check=True).stdout.split()
    pkg = into / "_synth_before"
    pkg.mkdir(parents=True)
    for name in names:
        if name.endswith(".py"):
            src = subprocess.run([*git, "show", f"{rev}:{name}"], capture_output=True, check=True).stdout
            (pkg / Path(name).name).write_bytes(src)
    spec = importlib.util.spec_from_file_location("spvtp_bench._synth_before", pkg / "__init__.py",
                                                  submodule_search_locations=[str(pkg)])
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return importlib.import_module("spvtp_bench._synth_before.generator")


def tree_digest(root: Path) -> dict[str, str]:
    """sha256 of every file under ``root``, by relative path."""
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def time_subset(gens: dict[str, ModuleType], scale: str, seed: int, n: int, work: Path
                ) -> tuple[dict[str, tuple[float, float]], dict[str, list[str]], int, int]:
    """Write ``n`` evenly spread episodes with each generator, alternating; (wall s, CPU s) and entries per name."""
    from spvtp_bench.io import dumps_pretty

    first = next(iter(gens.values()))
    plans = first.plan_episodes(scale, seed)
    picks = [plans[i] for i in np.unique(np.linspace(0, len(plans) - 1, n).round().astype(int))]
    sc = first.resolve_scale(scale)
    times = {name: [0.0, 0.0] for name in gens}
    entries: dict[str, list[str]] = {name: [] for name in gens}
    for k, plan in enumerate(picks):
        order = list(gens) if k % 2 == 0 else list(gens)[::-1]
        for name in order:
            t0, c0 = time.perf_counter(), time.process_time()
            annotation, truth = gens[name]._write_one((plan, seed, sc, str(work / name), "rendered"))
            times[name][0] += time.perf_counter() - t0
            times[name][1] += time.process_time() - c0
            entries[name].append(dumps_pretty({"key": plan.key, "annotation": annotation, "truth": truth}))
    return {k: (v[0], v[1]) for k, v in times.items()}, entries, len(picks), len(plans)


def _cpu_s() -> float:
    """CPU seconds of this process and of its finished worker processes."""
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + kids.ru_utime + kids.ru_stime


def time_full(gens: dict[str, ModuleType], scale: str, seed: int, workers: int, work: Path
              ) -> tuple[dict[str, tuple[float, float]], int]:
    """``generate`` the whole scale with each generator in turn; (wall s, CPU s with the workers') per name."""
    times = {}
    for name, gen in gens.items():
        t0, c0 = time.perf_counter(), _cpu_s()
        gen.generate(work / name, scale=scale, seed=seed, workers=workers)
        times[name] = (time.perf_counter() - t0, _cpu_s() - c0)
    return times, len(next(iter(gens.values())).plan_episodes(scale, seed))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", default="small")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--episodes", type=int, default=12, help="episodes of the scale to time (default 12)")
    ap.add_argument("--full", action="store_true", help="time `generate` on the whole scale instead")
    ap.add_argument("--workers", type=int, default=1, help="processes per generator with --full (default 1)")
    ap.add_argument("--before", default=BEFORE_REV, help="git revision of the previous generator")
    args = ap.parse_args()

    import av  # noqa: F401  (imported before the clock starts, for both generators alike)
    import zarr  # noqa: F401

    from spvtp_bench.synth import generator as current

    work = Path(tempfile.mkdtemp(prefix="spvtp-bench-synth-"))
    try:
        gens = {"previous": load_before(args.before, work / "pkg"), "current": current}
        if args.full:
            times, n = time_full(gens, args.scale, args.seed, args.workers, work)
            entries: dict[str, list[str]] = {name: [] for name in gens}
            print(f"synth --scale {args.scale} --seed {args.seed}: all {n} episodes, {args.workers} process(es) each")
        else:
            times, entries, n, total = time_subset(gens, args.scale, args.seed, args.episodes, work)
            print(f"synth --scale {args.scale} --seed {args.seed}: {n} of its {total} episodes, spread evenly, "
                  f"1 process, the generators taking turns (--full for all)")
        labels = {"previous": f"previous generator (git {args.before[:12]})", "current": "current generator"}
        for name, (wall, cpu) in times.items():
            print(f"{labels[name]:38s} {wall:7.1f} s wall ({n / wall:5.2f} episodes/s), {cpu:7.1f} s CPU "
                  f"({n / cpu if cpu else float('nan'):5.2f} episodes/CPU-s)")
        (w0, c0), (w1, c1) = times["previous"], times["current"]
        print(f"speed-up: {w0 / w1:.2f}x wall, {c0 / c1:.2f}x CPU (goal >= 2x)")
        digests = {name: tree_digest(work / name) for name in gens}
        same_files = digests["previous"] == digests["current"]
        same_entries = entries["previous"] == entries["current"]
        if same_files and same_entries:
            print(f"byte-identical: {len(digests['current'])} files, {len(entries['current'])} annotation and "
                  "truth entries")
            return 0
        diff = sorted(k for k in digests["previous"].keys() | digests["current"].keys()
                      if digests["previous"].get(k) != digests["current"].get(k))
        print(f"NOT byte-identical: {len(diff)} files differ (first: {diff[:3]}), entries equal: {same_entries}")
        return 1
    finally:
        shutil.rmtree(work, ignore_errors=True)
        sys.modules.pop("spvtp_bench._synth_before", None)


if __name__ == "__main__":
    sys.exit(main())
