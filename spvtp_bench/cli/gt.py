"""placeholder"""
import click


@click.command("gt")
def command() -> None:
    """Not yet available."""
    raise click.ClickException("not implemented yet")
