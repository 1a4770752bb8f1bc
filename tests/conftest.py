import os
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"

# Tests that take seconds (measured: `pytest --durations=40`), marked here so that their
# files need no edit; a test module may also mark its own with @pytest.mark.slow. Node ids
# without the parameter part; an id that no longer exists is simply not matched.
SLOW = {
    "test_ampc.py::test_lemma1_on_the_closed_loop",
    "test_ampc.py::test_tube_coefficients_bound_the_condensed_E_blocks_and_are_attained",
    "test_dynamixel.py::test_armed_run_through_the_cli_completes_and_leaves_torque_off",
    "test_dynamixel.py::test_sigkill_of_the_controller_leaves_the_servos_stopped_by_the_bus_watchdog",
    "test_eampc.py::test_condensed_problem3_matches_direct_prediction",
    "test_pincherx.py::test_pincherx_reach_is_deterministic_across_fresh_partition_builds",
    "test_pincherx.py::test_pincherx_reach_runs_to_the_stop_rule_with_the_3d_recording",
    "test_pincherx.py::test_fk_matches_the_urdf_chain_and_the_mr_description",
    "test_run.py::test_compare_reads_runs_from_mcap_and_plots",
    "test_run.py::test_shipped_scenarios_validate_and_catalogue_lists_components",
    "test_run.py::test_sigkill_of_runner_and_logger_leaves_recoverable_data",
    "test_sweep.py::test_compare_aggregates_a_sweep_and_plots_it",
    "test_sweep.py::test_killed_sweep_resumes_and_runs_only_the_missing_points",
    "test_sweep.py::test_local_and_dask_give_identical_metrics",
}


def pytest_collection_modifyitems(config, items):
    """``slow``: the tests above. ``hardware``: every test skipped without the DYNAMIXEL SDK
    (the 'hardware' extra): they drive the real SDK against the servo-bus emulator."""
    for item in items:
        name = item.nodeid.rsplit("/", 1)[-1].split("[", 1)[0]
        if name in SLOW:
            item.add_marker(pytest.mark.slow)
        if any("dynamixel-sdk" in str(m.kwargs.get("reason", "")) for m in item.iter_markers("skipif")):
            item.add_marker(pytest.mark.hardware)


@pytest.fixture(scope="module")
def fresh_partition_cache(tmp_path_factory):
    """EAMPC partitions built as on a fresh machine, in a cache of the module's own (use with
    ``pytestmark = pytest.mark.usefixtures("fresh_partition_cache")``)."""
    old = os.environ.get("RAMPC_CACHE_DIR")
    os.environ["RAMPC_CACHE_DIR"] = str(tmp_path_factory.mktemp("partitions"))
    yield
    if old is None:
        os.environ.pop("RAMPC_CACHE_DIR", None)
    else:
        os.environ["RAMPC_CACHE_DIR"] = old


@pytest.fixture
def aircraft_nmpc() -> dict:
    return yaml.safe_load((SCENARIOS / "aircraft_nmpc.yaml").read_text())


def rampc_cmd(*args) -> list[str]:
    """The CLI as a user runs it, in a subprocess (real signals, real exit codes)."""
    return [sys.executable, "-m", "rampc_cli", *map(str, args)]


def load(name: str) -> dict:
    """A shipped scenario as data (scenarios/NAME.yaml)."""
    return yaml.safe_load((SCENARIOS / f"{name}.yaml").read_text())


def run_logged(tmp_path_factory, data: dict, tag: str):
    """Run a scenario (inline logger, no Rerun) into a fresh directory; ``(result, log)``."""
    from rampc_cli.record.mcap_read import read_mcap
    from rampc_cli.runner import execute
    from rampc_cli.scenario import Scenario

    res = execute(Scenario.model_validate(data), tmp_path_factory.mktemp(tag), rerun="off", logger="inline")
    assert res.status == "completed", res.error
    return res, read_mcap(res.run_dir.path / "log.mcap")
