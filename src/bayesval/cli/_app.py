"""The Typer application object shared by the command modules."""

import typer

app = typer.Typer(no_args_is_help=True, add_completion=False,
                  help="Bayesian validation of an abstract vehicle model against a reference.")
