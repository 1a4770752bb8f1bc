"""Explicit MPC, the mp-QP family: the parametric QP and its critical regions (``mpqp``), the
partition build (``build``), separable per-block partitions (``blocks``), the trusted disk
cache (``cache``), the compiled point-location kernel (``kernel``) and the C export
(``export``)."""
