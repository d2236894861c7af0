"""placeholder"""
import click


@click.command("compare")
def command() -> None:
    """Not yet available."""
    raise click.ClickException("not implemented yet")
