"""``spvtp-bench gt DATA_ROOT --manifest M --out GT_DIR`` (or ``--synthetic SCALE`` instead of DATA_ROOT)."""

from __future__ import annotations

from typing import Any

import click

from ..errors import ConfigError
from ..io import refuse_output_over_inputs
from ..protocol import load_manifest
from ..submission import build_gt, register_gt, registry_path, write_gt
from ..submission.bundle import check_gt_output
from .options import config_from, sample_options


def _write_synthetic_gt(scale: str, data_seed: int, manifest: Any, out: str, cfg: Any, width: int | None,
                        height: int | None, overwrite: bool) -> dict[str, Any]:
    """The bundle of a synthetic protocol from the generator's arrays (no video), written as ``build_gt`` does."""
    from ..data.dataset import EgoSPTDataset
    from ..synth import simulated_index

    index = simulated_index(scale, data_seed, manifest.keys("val"), cfg, width=width, height=height)
    return write_gt(EgoSPTDataset.from_index(index, manifest, "val"), out, register=False, overwrite=overwrite)


@click.command("gt")
@click.argument("data_root", type=click.Path(), required=False)
@click.option("--manifest", required=True, type=click.Path(), help="split_manifest.json")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Ground-truth bundle folder.")
@click.option("--no-register", is_flag=True, help="Do not record the bundle in the local store.")
@click.option("--overwrite", is_flag=True, help="Replace a bundle of another protocol already in OUT.")
@click.option("--synthetic", type=click.Choice(["tiny", "small", "full"]), default=None,
              help="Instead of DATA_ROOT: the bundle of `synth --scale SCALE` computed from the generator's arrays, "
                   "without rendering video (byte-identical to the bundle of the rendered data; minutes, not hours).")
@click.option("--data-seed", type=int, default=0, show_default=True, help="With --synthetic: synth's --seed.")
@click.option("--width", type=int, default=None, help="With --synthetic: synth's --width (the boxes depend on it).")
@click.option("--height", type=int, default=None, help="With --synthetic: synth's --height.")
@sample_options
def command(data_root: str | None, manifest: str, out: str, no_register: bool, overwrite: bool,
            synthetic: str | None, data_seed: int, width: int | None, height: int | None, **kw: object) -> None:
    """Build the validation ground-truth bundle and its protocol id.

    OUT is a new or empty folder, or a bundle: one of the same protocol is rebuilt, one of another protocol is
    replaced only with --overwrite. Never inside a data root or another bundle, nor in a non-empty other folder.
    """
    cfg = config_from(kw)  # a bad sample option fails before anything is read
    if (data_root is None) == (synthetic is None):
        raise ConfigError("pass either DATA_ROOT or --synthetic SCALE (not both, not neither)",
                          fix="e.g. `spvtp-bench gt DATA_ROOT --manifest M --out GT` or "
                              "`spvtp-bench gt --synthetic full --manifest protocols/synthetic-full/split_manifest.json "
                              "--width 128 --height 72 --out GT`")
    if synthetic is None and (width or height or data_seed):
        raise ConfigError("--data-seed, --width and --height describe a synthetic dataset", fix="add --synthetic SCALE")
    m = load_manifest(manifest)
    check_gt_output(out)  # a folder it may never write fails before the work
    refuse_output_over_inputs(out, [data_root, manifest], "ground-truth bundle", replaces_folder=True)
    if synthetic is not None:
        p = _write_synthetic_gt(synthetic, data_seed, m, out, cfg, width, height, overwrite)
    else:
        assert data_root is not None
        p = build_gt(data_root, m, out, cfg, register=False, overwrite=overwrite)
    click.echo(f"wrote {out}: {p['n_samples']} samples, {p['n_episodes']} episodes")
    click.echo(f"protocol_id {p['protocol_id']}")
    if not no_register:
        previous = register_gt(str(p["protocol_id"]), out)
        click.echo(f"registered in {registry_path()}" + (f" (it pointed at {previous} before)" if previous else ""))
