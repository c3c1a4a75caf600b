"""Command-line interface (Typer)."""

import typer

app = typer.Typer(no_args_is_help=True, add_completion=False, help="Bayesian validation of vehicle models.")


@app.callback()
def main() -> None:
    """bayesval: validate an abstract vehicle model against a reference by Bayesian hypothesis testing."""
