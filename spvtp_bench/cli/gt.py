"""``spvtp-bench gt DATA_ROOT --manifest M --out GT_DIR``."""

from __future__ import annotations

import click

from ..protocol import load_manifest
from ..submission import build_gt, register_gt, registry_path
from .options import config_from, sample_options


@click.command("gt")
@click.argument("data_root", type=click.Path())
@click.option("--manifest", required=True, type=click.Path(), help="split_manifest.json")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Ground-truth bundle folder.")
@click.option("--no-register", is_flag=True, help="Do not record the bundle in the local store.")
@sample_options
def command(data_root: str, manifest: str, out: str, no_register: bool, **kw: object) -> None:
    """Build the validation ground-truth bundle and its protocol id."""
    m = load_manifest(manifest)
    p = build_gt(data_root, m, out, config_from(kw), register=False)
    click.echo(f"wrote {out}: {p['n_samples']} samples, {p['n_episodes']} episodes")
    click.echo(f"protocol_id {p['protocol_id']}")
    if not no_register:
        previous = register_gt(str(p["protocol_id"]), out)
        click.echo(f"registered in {registry_path()}" + (f" (it pointed at {previous} before)" if previous else ""))
