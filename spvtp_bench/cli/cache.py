"""``spvtp-bench cache info|clear``: the predecoded frame cache (nothing evicts it on its own)."""

from __future__ import annotations

import json

import click

from ..data.frames import CACHE_ENV, cache_info, clear_cache

_CACHE_DIR = click.option("--cache-dir", type=click.Path(file_okay=False), default=None,
                          help=f"Cache folder (default ${CACHE_ENV} or ~/.cache/spvtp-bench).")


def _size(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024  # type: ignore[assignment]
    return f"{n} B"


@click.group("cache")
def command() -> None:
    """Inspect or empty the frame cache that predict, interventions and conformance fill."""


@command.command("info")
@_CACHE_DIR
@click.option("--json", "as_json", is_flag=True, help="Print the facts as JSON.")
def info_command(cache_dir: str | None, as_json: bool) -> None:
    """Show where the frame cache is, how many entries it holds and its size."""
    info = cache_info(cache_dir)
    if as_json:
        click.echo(json.dumps(info, indent=2, sort_keys=True))
        return
    click.echo(f"location {info['frames_directory']}")
    click.echo(f"entries  {info['entries']}")
    click.echo(f"size     {_size(info['bytes'])} ({info['bytes']} bytes)")


@command.command("clear")
@_CACHE_DIR
def clear_command(cache_dir: str | None) -> None:
    """Delete every frame cache entry (they are rebuilt from the videos when needed)."""
    info = clear_cache(cache_dir)
    click.echo(f"removed {info['entries']} entries ({_size(info['bytes'])}) from {info['frames_directory']}")
