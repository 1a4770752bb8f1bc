"""The dissertation's figures (plotting only; the commands live in rampc_cli.cli)."""
