"""placeholder"""
import click


@click.command("score")
def command() -> None:
    """Not yet available."""
    raise click.ClickException("not implemented yet")
