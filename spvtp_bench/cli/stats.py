"""``spvtp-bench stats DATA_ROOT --manifest M --out DIR``."""

from __future__ import annotations

import click

from ..data.stats import compute_stats
from ..io import check_output_path, refuse_protected_output
from ..protocol import load_manifest
from .options import config_from, sample_options


@click.command("stats")
@click.argument("data_root", type=click.Path())
@click.option("--manifest", required=True, type=click.Path(), help="split_manifest.json")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Output folder.")
@click.option("--outliers", default=50, show_default=True, help="Rows in each outliers_*.csv.")
@click.option("--no-images", is_flag=True, help="Skip image_stats.csv (no video decoding).")
@sample_options
def command(data_root: str, manifest: str, out: str, outliers: int, no_images: bool, **kw: object) -> None:
    """Write summary.json and the statistics CSV files (never into a ground-truth bundle or a data root)."""
    m = load_manifest(manifest)
    refuse_protected_output(out, "statistics")  # never into a ground-truth bundle or a data root (DATA_ROOT too)
    check_output_path(out, folder=True)  # an unwritable --out fails before the work
    s = compute_stats(data_root, m, out, config_from(kw), n_outliers=outliers,
                      image_stats=not no_images)
    e, n = s["episodes"], s["samples"]
    click.echo(f"episodes {e['train']} train / {e['val']} val; samples {n['train']} / {n['val']}")
    click.echo(f"mean strided length {s['mean_strided_length']:.1f}, samples/episode {s['mean_samples_per_episode']:.1f}")
    click.echo(f"mean relative translation {s['mean_relative_translation_cm']:.2f} cm, final displacement "
               f"{s['mean_final_displacement_cm']:.2f} cm, "
               f"gripper {s['mean_gripper_width_mm']:.1f} mm")
    click.echo(f"scene total variation train/val: {s['scene_tv_episodes']:.4f} over episodes (the paper's 0.0015), "
               f"{s['scene_tv_samples']:.4f} over samples")
    click.echo(f"wrote {out}")
