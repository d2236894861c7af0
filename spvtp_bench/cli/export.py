"""``spvtp-bench export lerobot DATA_ROOT --manifest M --out DIR``: EgoSPT in other toolkits' formats."""

from __future__ import annotations

import click

from ..data.dataset import SPLITS
from ..harness.prompts import VARIANTS
from ..interop.lerobot import DEFAULT_REPO_ID, DEFAULT_VARIANT, export_lerobot
from .options import config_from, sample_options


@click.group("export")
def command() -> None:
    """Write EgoSPT in another toolkit's dataset format."""


@command.command("lerobot")
@click.argument("data_root", type=click.Path())
@click.option("--manifest", required=True, type=click.Path(), help="split_manifest.json")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="The LeRobot dataset folder (new or empty).")
@click.option("--split", type=click.Choice(SPLITS), default="all", show_default=True,
              help="Which episodes of the manifest; with all, info.json's splits keep train and val apart.")
@click.option("--variant", type=click.Choice(list(VARIANTS)), default=DEFAULT_VARIANT, show_default=True,
              help="Prompt variant: how the first frame is rendered and which coordinates are given.")
@click.option("--repo-id", default=DEFAULT_REPO_ID, show_default=True, help="LeRobot's repo id (a name; nothing is uploaded).")
@click.option("--overwrite", is_flag=True, help="Replace an export of other inputs already in OUT.")
@click.option("--no-progress", is_flag=True, help="No progress bar.")
@sample_options
def lerobot_command(data_root: str, manifest: str, out: str, split: str, variant: str, repo_id: str,
                    overwrite: bool, no_progress: bool, **kw: object) -> None:
    """A LeRobot v3 dataset: one frame per strided step (needs the [lerobot] extra, Python >= 3.12).

    Camera video and first frame at --image-size, the pose relative to the episode's first step as
    observation.state, the next step's pose as action, the prompts, the task and the manifest's split.
    Written atomically: OUT is a finished export or untouched; a rerun on the same inputs writes nothing.
    """
    info = export_lerobot(data_root, manifest, out, split=split, variant=variant, config=config_from(kw),
                          repo_id=repo_id, overwrite=overwrite, progress=not no_progress)
    for folder in info.get("removed_partials", []):
        click.echo(f"removed {folder}: the partial export of an interrupted run", err=True)
    for folder in info.get("other_partials", []):
        click.echo(f"note: {folder} is a partial export of another run that may still be writing (remove it by "
                   "hand if none is)", err=True)
    splits = ", ".join(f"{k} episodes {v}" for k, v in info["splits"].items())
    verb = "unchanged" if info.get("unchanged") else "wrote"
    click.echo(f"{verb} {out}: {info['n_episodes']} episodes, {info['n_frames']} frames at {info['fps']} fps ({splits})")
