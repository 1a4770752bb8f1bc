"""What a controller can promise, and whether a run kept it.

``check`` holds the machinery (items, verdict, :class:`~rampc_cli.guarantees.check.Theory`);
``monitors`` the run-time monitors' frame; one module per controller family (``ampc`` for
AMPC and min-max, ``eampc``, ``lampc``, ``tube``, ``multistage``, ``nmpc``) holds its check
and its monitors, and each controller config names its family's ``Theory`` in its
``theory`` class attribute, so ``rampc check``, the manifest and the runner find it through
the config alone. Layer 3, beside the controllers whose theory it is."""
