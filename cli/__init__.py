"""seg2reg command line (typer). Thin: torch-side code is imported inside the commands."""
