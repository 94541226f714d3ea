"""Subcommands of `workbench`: one module each, discovered by `workbench.cli`."""
