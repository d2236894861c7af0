"""``spvtp-bench lerobot reference``: LeRobot's round trip on synthetic data, regenerated from the code."""

from __future__ import annotations

import click

from ..errors import ConfigError
from ..values import quote


@click.group("lerobot")
def command() -> None:
    """LeRobot: the measured round trip (export, lerobot-train, predict, score) on synthetic data."""


def _seeds(value: str) -> tuple[int, ...]:
    try:
        return tuple(int(x) for x in value.split(",") if x.strip())
    except ValueError:
        raise ConfigError(f"--seeds {quote(value, 80)} is not a comma-separated list of integers", fix="pass --seeds 42,0,1") from None


@command.command("reference")
@click.option("--scale", type=click.Choice(["tiny", "small", "full"]), default="small", show_default=True)
@click.option("--work", type=click.Path(file_okay=False), default=None,
              help="Scratch folder for data, the export, runs and predictions (finished stages are reused; it may "
                   "be SPOT's `spot reference --work`).")
@click.option("--seeds", default="42,0,1", show_default=True, help="One lerobot-train run per seed.")
@click.option("--steps", default=300, show_default=True, help="lerobot-train steps per run.")
@click.option("--batch-size", default=16, show_default=True)
@click.option("--threads", default=1, show_default=True, help="Torch threads of each lerobot-train (OMP_NUM_THREADS).")
@click.option("--num-workers", default=1, show_default=True, help="lerobot-train's data-loader workers.")
@click.option("--image-size", default=64, show_default=True, help="The export's and the policy's image side.")
@click.option("--resamples", default=10_000, show_default=True, help="Bootstrap resamples of the compares.")
@click.option("--allow-few-episodes", is_flag=True, help="Pass --allow-few-episodes to the compares (tiny scale).")
@click.option("--set", "settings", multiple=True,
              help="A lerobot-train option key=value for every run, replacing the default's (repeatable), e.g. "
                   "--set policy.dim_model=128.")
@click.option("--width", type=int, default=None, help="Video width of the synthetic data (as `synth --width`).")
@click.option("--height", type=int, default=None, help="Video height of the synthetic data (as `synth --height`).")
@click.option("--reference-root", type=click.Path(file_okay=False), default=None,
              help="Where synthetic-<scale>/lerobot/ is written (default: the repository's reference_results/).")
@click.option("--readme", type=click.Path(exists=True, dir_okay=False), default=None,
              help="Also rewrite this README's generated blocks.")
@click.option("--collect-only", is_flag=True, help="Write the reference folder from --work's outputs; run nothing.")
@click.option("--dry-run", is_flag=True, help="Print the commands and exit.")
@click.option("--verify", "verify_seed", type=int, default=None, metavar="SEED",
              help="Retrain the committed ACT run of SEED from its commands in --work (an empty folder) and report "
                   "how far it lands from the committed record: bit-identical, within the committed seeds' spread "
                   "(exit 0), or outside it (exit 1).")
def reference_command(scale: str, work: str | None, seeds: str, settings: tuple[str, ...], readme: str | None,
                      collect_only: bool, dry_run: bool, reference_root: str | None, verify_seed: int | None,
                      **kw: object) -> None:
    """Export synthetic-SCALE for LeRobot, train ACT with lerobot-train per seed, predict through the harness,
    score and bootstrap against the best simple baseline and SPOT, and write
    reference_results/synthetic-SCALE/lerobot/ with the exact commands (needs the [lerobot] extra)."""
    from .. import reference
    from ..reference import lerobot as lr

    merged = dict(lr.ACT_SETTINGS)
    for pair in settings:
        key, sep, value = pair.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set {quote(pair, 80)} is not key=value", fix="pass e.g. --set policy.dim_model=128")
        merged[key.strip()] = value.strip()
    o = lr.Options(scale=scale, seeds=_seeds(seeds), settings=tuple(merged.items()), **kw)  # type: ignore[arg-type]
    lr.check_options(o)
    root = reference_root or reference.REFERENCE_ROOT
    if dry_run:
        click.echo(lr.commands_text(o, root))
        return
    if work is None:
        raise ConfigError("--work is required to run or collect", fix="pass --work /tmp/lerobot-ref")
    if verify_seed is not None:
        from ..interop.lerobot import require_lerobot
        from ..reference import verify

        if collect_only or readme or settings:
            raise ConfigError("--verify retrains the committed run as committed: it goes with none of --collect-only, "
                              "--readme, --set", fix="drop them")
        o = lr.committed_options(o, verify_seed, root)
        require_lerobot()
        report = lr.verify_run(o, verify_seed, work, root, echo=click.echo)
        click.echo(verify.verify_text(report))
        if not verify.passed(report):
            raise SystemExit(1)
        return
    if not collect_only:
        from ..interop.lerobot import require_lerobot

        require_lerobot()
    dest = lr.collect(o, work, root) if collect_only else lr.regenerate(o, work, root, echo=click.echo)
    click.echo(f"wrote {dest}")
    if readme:
        names = reference.update_readme(readme, reference_root=root)
        click.echo(f"rewrote README blocks: {', '.join(names) or 'none'}")
