"""Subcommands of the ``minions`` CLI; each module has ``register(subparsers)``."""
