"""Backends (where the plant lives: simulation or hardware), disturbances and noise; the
catalogues are in :mod:`rampc_cli.registry`."""
