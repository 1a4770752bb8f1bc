"""Layer 0, configuration: the strict pydantic base and shared field types (``base``), the
hardened YAML loader (``yaml_loader``), FILE:LINE:COL error locations (``locations``,
``errors``), ``--set`` overrides (``overrides``), loading a model from a file (``load``),
capability vocabulary (``capabilities``), lazy imports (``lazy``), the shipped scenarios
(``shipped``). Imports nothing of rampc_cli outside this package; kept empty so that
importing one module does not import the others (``rampc --help`` imports none)."""
