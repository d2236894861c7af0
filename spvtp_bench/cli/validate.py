"""placeholder"""
import click


@click.command("validate")
def command() -> None:
    """Not yet available."""
    raise click.ClickException("not implemented yet")
