"""Subcommands of ``mca``; see ``mca_server.cli``."""
