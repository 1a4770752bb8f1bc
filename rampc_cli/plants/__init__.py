"""Plants: one module per plant, whose docstring is its manual page (docs/algorithms.md §5).
The catalogue is :data:`rampc_cli.registry.PLANTS`."""
