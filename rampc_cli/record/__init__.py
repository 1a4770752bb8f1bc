"""The record of a run: sinks (MCAP, Rerun) fed by the logger process, their readers,
and the run directory."""
