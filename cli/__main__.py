"""``python -m cli``: the stowbot CLI without the console script."""

from cli.main import app

app()
