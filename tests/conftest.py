import contextlib
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"

# A machine that sets PYTHONDONTWRITEBYTECODE would have pytest rewrite every test module's
# asserts again, in each worker, on every run (seconds of collection): the suite keeps its
# caches where Python keeps them (__pycache__, ignored by git), for this process only.
sys.dont_write_bytecode = False


# The modules that take longest (wall seconds on the idle 2-core machine, 2026-12-20), run
# first so that the two workers end together; any other module keeps its place after them.
HEAVY_FIRST = ("tests/falsify/test_falsify.py", "tests/backends/test_dynamixel.py",
               "tests/config/test_capabilities.py", "tests/sweep/test_sweep.py",
               "tests/sweep/test_warm.py", "tests/test_plugins.py", "tests/guarantees/test_monitors.py",
               "tests/test_hostile.py", "tests/runner/test_run.py", "tests/test_conformance.py")


def pytest_xdist_auto_num_workers(config):
    """``-n auto``: a worker per core and one more. Many tests wait in real time (an
    emulated servo's cycle, a child process, a sweep's workers) while their worker holds no
    CPU; the extra worker fills those waits (idle 2-core machine: 4 min 45 s against 5 min 10
    s with two). ``PYTEST_XDIST_AUTO_NUM_WORKERS`` still decides when set."""
    if os.environ.get("PYTEST_XDIST_AUTO_NUM_WORKERS"):
        return int(os.environ["PYTEST_XDIST_AUTO_NUM_WORKERS"])
    return len(os.sched_getaffinity(0)) + 1 if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1) + 1


def pytest_configure(config):
    """Bytecode for rampc_cli, once per session (in the xdist controller, before the workers
    start): the suite starts a few hundred ``rampc`` processes, and a machine that sets
    ``PYTHONDONTWRITEBYTECODE`` would recompile every module in each (~0.2 CPU-s). Written
    where Python itself writes it (``__pycache__``, ignored by git)."""
    if hasattr(config, "workerinput"):
        return
    import compileall

    compileall.compile_dir(ROOT / "rampc_cli", quiet=2)


def pytest_collection_modifyitems(config, items):
    """``hardware``: every test skipped without the DYNAMIXEL SDK (the 'hardware' extra):
    they drive the real SDK against the servo-bus emulator. (``slow`` is marked one way
    only: ``@pytest.mark.slow`` on the test, in its file.)

    xdist (``--dist loadgroup``): a module's tests run on one worker, in order, so its
    fixtures are made once (the group is the module), unless the module sets
    ``SPREAD_OVER_WORKERS = True`` (independent tests with cheap fixtures: each test may go
    to either worker). :data:`HEAVY_FIRST` modules are scheduled first, spread tests last."""
    for item in items:
        if any("dynamixel-sdk" in str(m.kwargs.get("reason", "")) for m in item.iter_markers("skipif")):
            item.add_marker(pytest.mark.hardware)
        if not getattr(item.module, "SPREAD_OVER_WORKERS", False) and item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::", 1)[0]))

    def rank(item) -> int:
        path = item.nodeid.split("::", 1)[0]
        if path in HEAVY_FIRST:
            return HEAVY_FIRST.index(path)
        return len(HEAVY_FIRST) + bool(getattr(item.module, "SPREAD_OVER_WORKERS", False))

    items.sort(key=rank)  # stable: the order within a module is kept


# Each LAMPC problem structure is compiled to C once per cache (rampc_cli.solvers.compiled),
# ~10 s for the crane and more on a loaded machine; the suite would pay it for every
# structure its tests build. tests/solvers/test_compiled.py tests the compiled path (and
# unsets this); everywhere else the interpreted SQP runs (the same iterates: that module
# checks it). Set before any test runs, so the subprocesses the tests start inherit it.
os.environ.setdefault("RAMPC_NO_JIT", "1")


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
    """The CLI as a user runs it, in a subprocess (real signals, real exit codes of a
    process): ``[python, -m, rampc_cli, *args]``."""
    return [sys.executable, "-m", "rampc_cli", *map(str, args)]


def rampc_in_process(*args, cwd=None) -> subprocess.CompletedProcess:
    """The CLI in this process (click's ``CliRunner``; no interpreter start-up), for tests
    where neither a signal nor a real process is under test: ``args`` as on the command
    line, run in ``cwd`` (default: here). Returns ``returncode``, ``stdout`` and ``stderr``
    like ``subprocess.run``; an exception that escapes the CLI's boundary (which would be a
    traceback for a user) is raised."""
    from click.testing import CliRunner

    from rampc_cli.cli import cli

    with contextlib.chdir(cwd) if cwd is not None else contextlib.nullcontext():
        res = CliRunner().invoke(cli, [str(a) for a in args], prog_name="rampc", catch_exceptions=True)
    if res.exception is not None and not isinstance(res.exception, SystemExit):
        raise res.exception
    return subprocess.CompletedProcess(list(args), res.exit_code, res.stdout, res.stderr)


def load(name: str) -> dict:
    """A shipped scenario as data (scenarios/NAME.yaml)."""
    return yaml.safe_load((SCENARIOS / f"{name}.yaml").read_text())


def smoke_duration(scn) -> float:
    """Three controller updates of a scenario (LAMPC, self-triggered, has no period: 0.3 s)."""
    c = scn.controller
    return 3 * getattr(c, getattr(c, "period_key", "period"), 0.1)


@pytest.fixture(scope="session")
def shipped_smoke_run(tmp_path_factory):
    """``run(stem, sets=(), env=None)``: the shipped scenario ``scenarios/STEM.yaml`` run as
    shipped for three updates (:func:`smoke_duration`; inline logger, no Rerun; EAMPC
    partitions built in a cache of its own, as on a fresh machine), made once per session
    and read by every test that needs it: test_conformance (it completes), record/test_schemas
    (its log's fields are described). ``env``: variables set during the run. Returns the
    :class:`~rampc_cli.runner.RunOutcome` (a failed run too: the test says why)."""
    from rampc_cli.runner import execute
    from rampc_cli.scenario import load_scenario

    runs: dict = {}
    cache = tmp_path_factory.mktemp("smoke_partitions")

    def run(stem: str, sets=(), env=None):
        key = (stem, tuple(sets))
        if key not in runs:
            path = str(SCENARIOS / f"{stem}.yaml")
            scn = load_scenario(path, list(sets))
            scn = load_scenario(path, list(sets), duration=smoke_duration(scn))
            with pytest.MonkeyPatch.context() as mp:
                for k, v in {"RAMPC_CACHE_DIR": str(cache), **(env or {})}.items():
                    mp.setenv(k, v)
                runs[key] = execute(scn, tmp_path_factory.mktemp(f"smoke_{stem}"), rerun="off",
                                    logger="inline")
        return runs[key]

    return run


def run_logged(tmp_path_factory, data: dict, tag: str):
    """Run a scenario (inline logger, no Rerun) into a fresh directory; ``(result, log)``."""
    from rampc_cli.record.mcap_read import read_mcap
    from rampc_cli.runner import execute
    from rampc_cli.scenario import Scenario

    res = execute(Scenario.model_validate(data), tmp_path_factory.mktemp(tag), rerun="off", logger="inline")
    assert res.status == "completed", res.error
    return res, read_mcap(res.run_dir.path / "log.mcap")
