"""placeholder"""
import click


@click.command("demo")
def command() -> None:
    """Not yet available."""
    raise click.ClickException("not implemented yet")
