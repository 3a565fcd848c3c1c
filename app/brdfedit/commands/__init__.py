"""Subcommands of the ``brdfedit`` command line (one module each)."""
