"""The `rulelang` command line: `main` dispatches to one module per subcommand."""

from rulelang.cli.main import main

__all__ = ["main"]
