"""The run metrics are a regression target: two short real runs (aircraft NMPC, one regulating,
one tracking with the softened problem) give exactly the metrics they gave before
``compute_metrics`` became a list of metric families — same keys, same order (``metrics.json``
and the sweep summary keep it), same numbers. The frozen values were computed by the
earlier, single-function implementation."""

import json

import pytest

from conftest import SCENARIOS
from rampc_cli.runner import execute
from rampc_cli.scenario import load_scenario

SOLVE_TIMES = ["solve_time_ms.median", "solve_time_ms.p95", "solve_time_ms.max", "solve_time_s.total"]

FROZEN = {
    "aircraft_nmpc": [
        ("duration", 1.0), ("total_cost", 1.6158799485853435), ("rms.x1", 1.0973522040025774),
        ("rms.x2", 0.6243006202695209), ("final_state_norm", 1.2986191509488298),
        ("max_violation.x1", 0.0), ("max_violation.x2", 0.0), ("rms.u", 1.4814460667577805),
        ("max_violation.u", 0.0), *((k, None) for k in SOLVE_TIMES), ("updates", 10),
        ("fallbacks", 0), ("relaxed", 0), ("monitors.input_excursion.violations", 0),
        ("monitors.input_excursion.worst_ratio", 0.0), ("monitors.state_excursion.violations", 0),
        ("monitors.state_excursion.worst_ratio", 0.0)],
    "aircraft_nmpc_tracking": [
        ("duration", 1.0), ("total_cost", 0.305353292401419), ("rms.x1", 1.7763012892771142),
        ("rms.x2", 1.2602852150496398), ("rms_tracking.x1", 0.5223236565543815),
        ("final_state_norm", 2.3577668153897573), ("max_violation.x1", 0.35770691957592016),
        ("max_violation.x2", 0.0), ("rms.u", 1.8036432630949943), ("max_violation.u", 0.0),
        *((k, None) for k in SOLVE_TIMES), ("updates", 10), ("fallbacks", 0), ("relaxed", 4),
        ("monitors.input_excursion.violations", 0), ("monitors.input_excursion.worst_ratio", 0.0),
        ("monitors.state_excursion.violations", 4),
        ("monitors.state_excursion.worst_ratio", 0.35770691957592016)],
}


@pytest.mark.parametrize("name", sorted(FROZEN))
def test_metrics_of_a_short_run_equal_the_frozen_ones(tmp_path, name):
    scn = load_scenario(str(SCENARIOS / f"{name}.yaml"), duration=1.0)
    out = execute(scn, tmp_path, rerun="off", logger="inline")
    assert out.status == "completed", out.error
    written = json.loads(out.run_dir.metrics_path.read_text())
    assert list(written.items()) == list(out.metrics.items())  # metrics.json keeps the order
    expected = FROZEN[name]
    assert list(out.metrics) == [k for k, _ in expected]
    for key, value in expected:
        got = out.metrics[key]
        if value is None:  # a solve time: measured, not frozen
            assert isinstance(got, float) and got > 0, key
        elif isinstance(value, int):
            assert got == value and type(got) is int, key
        else:
            assert got == pytest.approx(value, rel=1e-9, abs=1e-12), key



def test_the_block_integrals_are_the_segment_by_segment_ones_to_the_last_bit(tmp_path):
    """The metrics integrate each length's segments as one stacked block (a sweep point's
    metrics cost a third of what they did): exactly the numbers of the segments one by one,
    also when the segments differ in length (every third one cut short here)."""
    import numpy as np

    from rampc_cli.analysis.metrics import Record, compute_metrics
    from rampc_cli.record.mcap_read import read_mcap

    scn = load_scenario(str(SCENARIOS / "aircraft_nmpc.yaml"), duration=1.0)
    out = execute(scn, tmp_path, rerun="off", logger="inline")
    assert out.status == "completed", out.error
    assert compute_metrics(read_mcap(out.run_dir.mcap)) == out.metrics
    for ragged in (False, True):
        log = read_mcap(out.run_dir.mcap)
        if ragged:
            for seg in log.messages["/truth/segment"][::3]:
                seg["t"], seg["x"] = seg["t"][:-4], seg["x"][:-4]
        r = Record.of(log)
        assert r.groups and sum(len(g.idx) for g in r.groups) == len(r.t)
        assert len({len(t) for t in r.t}) == 1 + ragged
        for i in range(r.X.shape[1]):
            f = lambda x, i=i: (x[..., i] - 0.3) ** 2  # noqa: E731
            assert r.state_integral(f) == r.integral([f(xs) for xs in r.x])
        v = np.sin(r.X[:, 0]) * r.u_held[:, 0]
        cuts = np.cumsum([len(t) for t in r.t])[:-1]
        assert r.sample_integral(v) == r.integral(np.split(v, cuts))
        assert np.array_equal(r.u_held, np.concatenate(
            [np.repeat(np.asarray(u, float)[None, :], len(t), 0) for u, t in zip(r.u_dense, r.t)]))
