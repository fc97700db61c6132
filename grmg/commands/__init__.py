"""Command groups of the `grmg` CLI, one module each, registered from `grmg.cli.build_parser`."""
