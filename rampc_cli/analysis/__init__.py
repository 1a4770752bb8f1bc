"""Reading runs back: metrics, comparison, and the dissertation's figures."""
