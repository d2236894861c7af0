"""``spvtp-bench split DATA_ROOT --out split_manifest.json``."""

from __future__ import annotations

import click

from ..protocol import check_manifest_output, manifest_for_root, write_manifest


@click.command("split")
@click.argument("data_root", type=click.Path())
@click.option("--seed", default=42, show_default=True, help="Split seed.")
@click.option("--val-ratio", default=0.1, show_default=True, help="Fraction of each scene's tasks for validation.")
@click.option("--out", type=click.Path(dir_okay=False), default="split_manifest.json", show_default=True)
def command(data_root: str, seed: int, val_ratio: float, out: str) -> None:
    """Freeze the deterministic scene-task split into a hashed manifest.

    An existing OUT is replaced only when it is a split manifest; never inside a ground-truth bundle or a data root.
    """
    # an unwritable --out, one in a bundle or a data root, or an existing file that is no split manifest fails
    # before the scan
    check_manifest_output(out)
    m = manifest_for_root(data_root, seed, val_ratio)
    write_manifest(m, out)
    n = m.content["n_episodes"]
    click.echo(f"wrote {out}: {n['train']} train / {n['val']} val episodes, sha256 {m.sha256[:16]}")
