"""Controllers: each module defines its ``Config`` (``type:``) next to its class; the
catalogue is :data:`rampc_cli.registry.CONTROLLERS`."""
