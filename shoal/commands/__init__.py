"""One module per `shoal` subcommand; see shoal/cli.py."""
