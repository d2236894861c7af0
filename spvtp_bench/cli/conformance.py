"""``spvtp-bench conformance --predictor P``."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import click

from ..harness.conformance import run_conformance
from ..harness.registry import load_predictor, parse_args
from ..harness.runner import RunSpec
from ..protocol import load_manifest


@click.command("conformance")
@click.option("--predictor", "predictor_spec", required=True)
@click.option("--predictor-arg", "predictor_args", multiple=True)
@click.option("--data-root", type=click.Path(), default=None, help="Default: a fresh tiny synthetic dataset.")
@click.option("--manifest", type=click.Path(), default=None)
@click.option("--variant", default="vision_bbox_and_bbox", show_default=True)
@click.option("--samples", default=24, show_default=True)
@click.option("--closed-loop", "closed_loop", is_flag=True,
              help="Also in the loop (synthetic roots): an episode's rollout is the same after another episode's.")
def command(predictor_spec: str, predictor_args: tuple[str, ...], data_root: str | None, manifest: str | None,
            variant: str, samples: int, closed_loop: bool) -> None:
    """Check a predictor: shape, finiteness, determinism, batch/order invariance, leakage (and, with
    --closed-loop, that its rollouts in the synthetic twin do not depend on what it drove before)."""
    from ..synth import generate, synthetic_manifest

    predictor = load_predictor(predictor_spec, parse_args(predictor_args))
    with tempfile.TemporaryDirectory(prefix="spvtp-conf-") as tmp:
        if data_root is None:
            data_root = str(_tiny_root(generate))
            m = synthetic_manifest("tiny")
        else:
            if manifest is None:
                raise click.UsageError("--manifest is required with --data-root")
            m = load_manifest(manifest)
        spec = RunSpec(data_root=data_root, manifest=m, variant=variant, cache_dir=str(Path(tmp) / "cache"))
        results = run_conformance(predictor, spec, n_samples=samples)
        if closed_loop and all(r.ok for r in results):
            results.append(_in_the_loop(predictor, spec))
    for r in results:
        click.echo(r.line())
    failed = [r for r in results if not r.ok]
    click.echo("conformant" if not failed else f"{len(failed)} check(s) failed")
    if failed:
        raise click.exceptions.Exit(1)


def _in_the_loop(predictor: Any, spec: RunSpec) -> Any:
    from ..closed_loop.rollout import RolloutSpec, lifecycle_check, open_setting
    from ..harness.api import ensure_setup
    from ..harness.conformance import CheckResult
    from ..harness.runner import make_context

    setting = open_setting(RolloutSpec(spec.data_root, spec.manifest, variant=spec.variant,
                                       cache_dir=spec.cache_dir).check())
    ensure_setup(predictor, make_context(spec, setting.ds, setting.protocol_id))
    ok, detail = lifecycle_check(predictor, setting, spec.seed)
    return CheckResult("closed loop: rollouts independent of earlier episodes", ok, detail,
                       "keep no state across samples but what reset(seed) clears")


def _tiny_root(generate: Any) -> Path:
    """The tiny synthetic dataset the checks run on by default: synthesised once into the cache folder
    (``$SPVTP_CACHE_DIR/conformance/``, by generator version) and reused by later calls; built aside and renamed
    into place, so an interrupted build is never reused."""
    import shutil

    from ..data.frames import default_cache_dir
    from ..demo import _reusable
    from ..synth.generator import GENERATOR_VERSION

    root = default_cache_dir() / "conformance" / f"tiny-seed0-g{GENERATOR_VERSION}"
    if _reusable(root, "tiny", 0):
        click.echo(f"reusing the tiny synthetic dataset at {root}", err=True)
        return root
    click.echo(f"synthesising the tiny synthetic dataset once (cached at {root}; a minute or two) ...", err=True)
    root.parent.mkdir(parents=True, exist_ok=True)
    aside = Path(tempfile.mkdtemp(prefix=".tiny-", dir=root.parent))
    try:
        generate(aside / "tiny", scale="tiny", seed=0)
        shutil.rmtree(root, ignore_errors=True)
        (aside / "tiny").rename(root)
    finally:
        shutil.rmtree(aside, ignore_errors=True)
    return root
