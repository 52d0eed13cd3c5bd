"""One module per ``vehrecon`` subcommand, each with ``register(subparsers)``."""
