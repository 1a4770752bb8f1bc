"""Fuzz campaign (issue 16 item 9): hostile bytes and arguments fed to the real CLI.

Property, for every example: the exit code is 0, 1 or 2, no traceback is printed, the
command ends within a bound of CPU work (this process's CPU time, not wall time: a busy
machine is slower, not more work), and nothing is written outside the chosen output folder.
Hypothesis runs derandomized (fixed seed), a few dozen examples per target by default;
``RAMPC_FUZZ_EXAMPLES=2000`` runs the long mode, and ``RAMPC_FUZZ_REPORT=FILE`` appends
the counts (tried / clean error / anything else) of each target to FILE as JSON lines.
"""

import collections
import json
import os
import shutil
import time
from pathlib import Path

import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import SCENARIOS
from rampc_cli.cli import cli

EXAMPLES = int(os.environ.get("RAMPC_FUZZ_EXAMPLES", "0")) or None
SCN = SCENARIOS / "aircraft_nmpc.yaml"
BOUND_S = 60  # CPU seconds no single example may use (the short runs take < 2 s)


def fuzz_settings(default: int):
    return settings(max_examples=EXAMPLES or default, deadline=None, derandomize=True, database=None,
                    suppress_health_check=list(HealthCheck), print_blob=True)


COUNTS: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)


@pytest.fixture(scope="module", autouse=True)
def report():
    yield
    path = os.environ.get("RAMPC_FUZZ_REPORT")
    if path:
        with open(path, "a") as f:
            for target, c in COUNTS.items():
                f.write(json.dumps({"target": target, "examples": EXAMPLES, **c}) + "\n")


def files_under(root: Path) -> set[Path]:
    return {p for p in root.rglob("*")}


def invoke(target: str, args, allowed: Path, watched: Path):
    """Run the CLI; check the property; count the outcome."""
    before = files_under(watched)
    t0 = time.process_time()  # this process's CPU time: the work done, not the machine's load
    res = CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=True)
    took = time.process_time() - t0
    out = res.output
    COUNTS[target]["tried"] += 1
    ok = res.exit_code in (0, 1, 2) and "Traceback" not in out and (
        res.exception is None or isinstance(res.exception, SystemExit)) and took < BOUND_S
    new = {p for p in files_under(watched) - before
           if not (p == allowed or allowed in p.parents or p in allowed.parents)}
    ok = ok and not new
    COUNTS[target]["clean exit 0" if ok and res.exit_code == 0 else
                   f"clean error (exit {res.exit_code})" if ok else "anything else"] += 1
    assert res.exception is None or isinstance(res.exception, SystemExit), (args, repr(res.exception))
    assert "Traceback" not in out, (args, out)
    assert res.exit_code in (0, 1, 2), (args, res.exit_code, out)
    assert took < BOUND_S, (args, took)
    assert not new, (args, sorted(map(str, new))[:5])
    return res.exit_code, out


# ------------------------------------------------------------------ damaged run files


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Two small real runs (zstd and lz4 chunks, several chunks each) and a small sweep."""
    root = tmp_path_factory.mktemp("fuzz")
    made = []
    for comp in ("zstd", "lz4"):
        res = CliRunner().invoke(cli, ["run", str(SCN), "--rerun", "off", "--out", str(root / comp), "-q",
                                       "--duration", "4", "--set", f"logging.compression={comp}",
                                       "--set", "logging.flush_interval=0.01"])
        assert res.exit_code == 0, res.output
        made.append(Path(res.output.strip().splitlines()[-1]))
    res = CliRunner().invoke(cli, ["sweep", str(SCN), "--out", str(root / "sw"), "-q", "--duration", "0.3",
                                   "--seeds", "0..1", "--workers", "1"])
    assert res.exit_code == 0, res.output
    made.append(Path(res.output.strip().splitlines()[-1]))
    return made


damage = st.lists(st.tuples(st.sampled_from(["flip", "truncate", "overwrite", "insert", "delete"]),
                            st.floats(0, 1), st.binary(min_size=1, max_size=16)), min_size=1, max_size=4)


def damaged(data: bytes, ops) -> bytes:
    b = bytearray(data)
    for op, where, blob in ops:
        i = min(int(where * len(b)), max(len(b) - 1, 0))
        if op == "flip" and b:
            b[i] ^= blob[0] or 1
        elif op == "truncate":
            del b[i:]
        elif op == "overwrite":
            b[i:i + len(blob)] = blob
        elif op == "insert":
            b[i:i] = blob
        elif op == "delete":
            del b[i:i + len(blob)]
    return bytes(b)


@fuzz_settings(40)
@given(which=st.integers(0, 1), target=st.sampled_from(["log.mcap", "log.mcap", "manifest.json", "metrics.json"]),
       ops=damage, repair=st.booleans())
def test_damaged_run_files_never_traceback(runs, tmp_path_factory, which, target, ops, repair):
    work = tmp_path_factory.mktemp("dmg")
    d = work / "aircraft_nmpc" / "r"
    shutil.copytree(runs[which], d)
    (d / target).write_bytes(damaged((d / target).read_bytes(), ops))
    invoke("show damaged run", ["show", d, *(["--repair"] if repair else [])], d, work)
    invoke("compare damaged run", ["compare", runs[1 - which], d, "--format", "json"], d, work)


@fuzz_settings(25)
@given(target=st.sampled_from(["sweep.json", "p0000/manifest.json", "p0001/metrics.json", "p0000/log.mcap"]),
       ops=damage)
def test_damaged_sweep_files_never_traceback(runs, tmp_path_factory, target, ops):
    work = tmp_path_factory.mktemp("sdmg")
    d = work / "sw"
    shutil.copytree(runs[2], d)
    (d / target).write_bytes(damaged((d / target).read_bytes(), ops))
    invoke("compare damaged sweep", ["compare", d], d, work)


# ------------------------------------------------------------------ --set and sweep arguments

FIELDS = ["name", "seed", "duration", "description", "plant", "plant.x0", "plant.x0.0", "plant.type",
          "controller", "controller.horizon", "controller.period", "controller.cost.Q", "controller.cost.P",
          "controller.type", "disturbance", "disturbance.0", "noise", "noise.radius", "noise.type",
          "backend.method", "backend.rtol", "backend.divergence_limit", "logging.compression", "x", "0"]
scalars = st.one_of(
    st.sampled_from([".inf", "-.inf", ".nan", "1e400", "-1e400", "0", "-0", "1e-320", "2.0", "0.1",
                     "18446744073709551616", "9" * 5000, "null", "~", "true", "yes", "''", "'a/b'",
                     "../x", "*a", "&a [*a]", "!!python/object:os.system x", "{a: 1}", "[1, 2]",
                     "[[1, 0], [0, 1]]", "[.nan, 0]", "{type: sinusoid, amplitude: [1e308, 1e308]}",
                     "{type: affine_state, matrix: [[80, 0], [0, 80]]}", "\x00", "\t", "a" * 300]),
    st.text(max_size=30),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-2**70, 2**70).map(str))
values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=4).map(lambda v: "[" + ", ".join(v) + "]"),
                      max_leaves=8)
paths = st.one_of(st.sampled_from(FIELDS), st.text(alphabet="abcxyz0123._-/", min_size=0, max_size=20))


@fuzz_settings(40)
@given(sets=st.lists(st.tuples(paths, values), min_size=1, max_size=3))
def test_random_set_overrides_never_traceback(tmp_path_factory, sets):
    work = tmp_path_factory.mktemp("set")
    out = work / "a" / "b" / "out"
    args = ["run", SCN, "--rerun", "off", "--out", out, "-q", "--duration", "0.3"]
    for p, v in sets:
        args += ["--set", f"{p}={v}"]
    invoke("run --set", args, out, work)


seed_texts = st.one_of(
    st.sampled_from(["0..1", "0,1", "1..0", "0..1000000000", "0,0", "a", "-1", "0..", "..3", "", ",",
                     "0..99999,5", str(2**64), f"0..{2**64}", "٣", "0..1,2..3"]),
    st.text(alphabet="0123456789.,- ab", max_size=16))
grid_values = st.lists(st.one_of(scalars, st.sampled_from(["1.0", "1.5", "[1, 0]", "[0.5, 0.5]"])),
                       min_size=0, max_size=3).map(",".join)


@fuzz_settings(30)
@given(seeds=seed_texts, grid=st.lists(st.tuples(paths, grid_values), max_size=2),
       name=st.one_of(st.none(), st.sampled_from(["../../x", "/abs", "ok", "a/b", "..", "a" * 300]),
                      st.text(max_size=12)))
def test_random_sweep_grids_and_seeds_never_traceback(tmp_path_factory, seeds, grid, name):
    work = tmp_path_factory.mktemp("sw")
    out = work / "a" / "b" / "out"
    args = ["sweep", SCN, "--out", out, "-q", "--duration", "0.3", "--workers", "1", "--seeds", seeds]
    for p, v in grid:
        args += ["--grid", f"{p}={v}"]
    if name is not None:
        args += ["--name", name]
    invoke("sweep", args, out, work)


# ------------------------------------------------------------------ issue 27: the new commands and the API


@fuzz_settings(30)
@given(which=st.integers(0, 1), target=st.sampled_from(["log.mcap", "log.mcap", "log.mcap", "manifest.json"]),
       ops=damage, form=st.sampled_from(["csv", "parquet"]),
       topics=st.one_of(st.none(), st.sampled_from(["/plant/y", "plant/u,/truth/x", "/nope", ",", "/plant/y,/plant/y"])))
def test_export_of_damaged_run_files_never_traceback_and_is_never_silently_partial(
        runs, tmp_path_factory, which, target, ops, form, topics):
    from rampc_cli.record.salvage import read_log

    work = tmp_path_factory.mktemp("xdmg")
    d = work / "aircraft_nmpc" / "r"
    shutil.copytree(runs[which], d)
    (d / target).write_bytes(damaged((d / target).read_bytes(), ops))
    out = d / "data"
    code, text = invoke("export-data damaged run", ["export-data", d, "--format", form, "--out", out, "-q",
                                                    *(["--topics", topics] if topics else [])], d, work)
    note = read_log(d / "log.mcap").note
    if code == 0 and note:
        assert "recovered" in text, text  # a partial export says so


def call_api(target: str, fn):
    """Call an API function; the property: it returns, or raises a ValueError (one line:
    bad or damaged input), FileNotFoundError or KeyError; never anything else."""
    COUNTS[target]["tried"] += 1
    try:
        fn()
    except (ValueError, FileNotFoundError, KeyError) as exc:
        assert "\n" not in str(exc).strip(), str(exc)
        COUNTS[target][f"clean error ({type(exc).__name__})"] += 1
        return
    except Exception:
        COUNTS[target]["anything else"] += 1
        raise
    COUNTS[target]["clean return"] += 1


@fuzz_settings(30)
@given(which=st.integers(0, 1), target=st.sampled_from(["log.mcap", "log.mcap", "manifest.json", "metrics.json"]),
       ops=damage)
def test_open_run_of_damaged_run_files_raises_only_value_errors(runs, tmp_path_factory, which, target, ops):
    import warnings

    from rampc_cli.api import open_run

    work = tmp_path_factory.mktemp("admg")
    d = work / "aircraft_nmpc" / "r"
    shutil.copytree(runs[which], d)
    (d / target).write_bytes(damaged((d / target).read_bytes(), ops))

    def use():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            run = open_run(d)
        run.topics, run.note, run.metrics  # noqa: B018
        for topic in run.topics[:3]:
            run.table(topic)
        run.status  # noqa: B018 - last: a damaged manifest is a ValueError naming it
    call_api("api open_run damaged run", use)


@fuzz_settings(25)
@given(target=st.sampled_from(["sweep.json", "sweep.json", "p0000/manifest.json", "p0000/log.mcap"]), ops=damage)
def test_open_sweep_of_damaged_sweep_files_raises_only_value_errors(runs, tmp_path_factory, target, ops):
    import warnings

    from rampc_cli.api import open_sweep

    work = tmp_path_factory.mktemp("asdmg")
    d = work / "sw"
    shutil.copytree(runs[2], d)
    (d / target).write_bytes(damaged((d / target).read_bytes(), ops))

    def use():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sw = open_sweep(d)
        sw.records()
    call_api("api open_sweep damaged sweep", use)


@fuzz_settings(30)
@given(name=st.one_of(st.sampled_from(["ok", "../x", "a/../../x", "/tmp/abs_rampc_fuzz", "a/b", "..", ".x", "x.yaml",
                                       "a" * 300, "x\x00y", "-x"]), st.text(max_size=16)),
       source=st.sampled_from(["poly2_nmpc", "/dev/zero", "/dev/null", "nope", "big", "link", "dir", "fifo"]),
       planted=st.sampled_from([None, "link", "fifo", "dir"]), force=st.booleans())
def test_init_with_hostile_names_and_sources_never_traceback_or_escapes(tmp_path_factory, name, source, planted,
                                                                       force, monkeypatch):
    work = tmp_path_factory.mktemp("init")
    cwd = work / "here"
    cwd.mkdir()
    (work / "big.yaml").write_bytes(b"name: big\n" + b"#" * 1_100_000)
    (work / "link.yaml").symlink_to(SCN)
    (work / "dir").mkdir()
    os.mkfifo(work / "fifo.yaml")
    src = str(work / f"{source}.yaml") if source in ("big", "link", "fifo") else str(work / "dir") \
        if source == "dir" else source
    if planted and "\x00" not in name and "/" not in name and name not in (".", ".."):
        target = cwd / (name if name.endswith(".yaml") else name + ".yaml")
        try:
            if planted == "link":
                target.symlink_to(work / "victim.txt")
            elif planted == "fifo":
                os.mkfifo(target)
            else:
                target.mkdir()
        except OSError:
            pass
    monkeypatch.chdir(cwd)
    invoke("init", ["init", name, "--from", src, *(["--force"] if force else [])], cwd, work)
    assert not (work / "victim.txt").exists()


fault_specs = st.lists(st.tuples(
    st.sampled_from(["drop", "crc", "late", "vanish", "overload", "x", ""]),
    st.lists(st.tuples(st.sampled_from(["id", "p", "after", "count", "delay_ms", "back_after", "ids", "zz", ""]),
                       st.one_of(st.sampled_from(["1", "0", "-1", "6", "2+3", "*", "nan", "inf", "-5", "1e9",
                                                  "0.5", "", "a", "300", "1+"]), st.text(max_size=5))),
             max_size=3)), min_size=1, max_size=3).map(
    lambda items: ";".join(k + (":" + ",".join(f"{a}={b}" for a, b in kv) if kv else "") for k, kv in items))


@fuzz_settings(60)
@given(spec=st.one_of(fault_specs, st.text(max_size=30)))
def test_fault_specs_are_parsed_or_refused_in_one_line(spec):
    """A spec that parses starts an emulator that serves until Ctrl-C, so the CLI is run
    only for those the parser refuses: one line, exit 2."""
    from rampc_cli.dxl.faults import parse_faults

    try:
        parse_faults(spec, known_ids=range(1, 6))
    except ValueError as exc:
        assert "\n" not in str(exc)
        code, out = invoke("emulate --faults", ["emulate", "pincherx", "--faults", spec, "-q"], Path("/nonexistent"),
                           Path(os.environ.get("TMPDIR", "/tmp")) / "rampc-fuzz-none")
        assert code == 2 and out.startswith("error: --faults:") and len(out.strip().splitlines()) == 1, out
    else:
        COUNTS["emulate --faults"]["tried"] += 1
        COUNTS["emulate --faults"]["clean parse"] += 1


@pytest.fixture(scope="module")
def qp_entry(tmp_path_factory):
    from rampc_cli.controllers.nmpc import NmpcConfig
    from rampc_cli.plants.aircraft import AircraftConfig
    from rampc_cli.solvers import qp as qpmod

    root = tmp_path_factory.mktemp("qpc")
    old = os.environ.get("RAMPC_CACHE_DIR")
    os.environ["RAMPC_CACHE_DIR"] = str(root)
    spec = NmpcConfig(horizon=1.0, period=0.1, cost=dict(Q=[1, 1], R=[0.01], P=[1, 1])).ocp_spec(
        AircraftConfig(x0=[1.0, 1.0]).build())
    good = qpmod._matrices(spec)
    (entry,) = (root / "qp").glob("*.npz")
    yield spec, good, entry, entry.read_bytes()
    if old is None:
        os.environ.pop("RAMPC_CACHE_DIR", None)
    else:
        os.environ["RAMPC_CACHE_DIR"] = old


@fuzz_settings(30)
@given(ops=damage)
def test_damaged_qp_cache_entries_are_rebuilt_never_trusted(qp_entry, ops, capsys):
    import numpy as np

    from rampc_cli.solvers import qp as qpmod

    spec, good, entry, sound = qp_entry
    entry.write_bytes(damaged(sound, ops))
    COUNTS["qp cache damaged entry"]["tried"] += 1
    again = qpmod._matrices(spec)
    assert all(np.array_equal(again[k], good[k]) for k in good)
    COUNTS["qp cache damaged entry"]["clean (derived or verified)"] += 1
    capsys.readouterr()
