"""CLI subcommands, one module each (discovered by :func:`studio.cli.build_parser`)."""
