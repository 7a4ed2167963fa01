"""The ``gp3`` command line: one module per subcommand, each a thin adapter over the core."""
