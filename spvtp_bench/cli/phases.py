"""``spvtp-bench phases GT_DIR [--out DIR] [--json]``."""

from __future__ import annotations

import json

import click


@click.command("phases")
@click.argument("gt_dir", type=click.Path())
@click.option("--out", type=click.Path(file_okay=False), default=None,
              help="Write episodes.csv and segmentation.json here (boundaries and contacts in strided steps and raw "
                   "frames); never inside a ground-truth bundle or a data root.")
@click.option("--json", "as_json", is_flag=True, help="Print the diagnostics and stamp as JSON.")
def command(gt_dir: str, out: str | None, as_json: bool) -> None:
    """Segment every validation episode of a ground-truth bundle and explain it (paths, confidence, order)."""
    from pathlib import Path

    from ..analysis.report import write_segmentation
    from ..analysis.segmentation import segment_bundle
    from ..analysis.tables import flagged_episodes_text, segmentation_text
    from ..io import check_output_path, refuse_protected_output
    from ..submission import load_gt

    if out is not None:
        check_output_path(out, folder=True)
        refuse_protected_output(out, "segmentation")
    seg = segment_bundle(load_gt(gt_dir))
    diag = seg.diagnostics()
    if out is not None:
        write_segmentation(Path(out).expanduser(), seg)
    if as_json:
        click.echo(json.dumps({**seg.stamp(), "diagnostics": diag}, indent=2, sort_keys=True))
        return
    click.echo(segmentation_text(diag))
    click.echo(flagged_episodes_text(seg))
    if out is not None:
        click.echo(f"wrote {out}/episodes.csv and {out}/segmentation.json")
