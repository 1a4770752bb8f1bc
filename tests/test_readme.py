"""Every `rampc …` command in README.md runs as written (the README is parsed on every run).

What counts as a command:

- in a fenced code block: every line (or ``&&``-segment of a line) that starts with
  ``rampc`` / ``.venv/bin/rampc`` or assigns one (``A=$(rampc run …)``); in a block that
  shows a shell prompt (``$ …``) only the prompted lines. A block runs as one bash script
  in a shared working directory (variables carry from line to line; other commands, e.g.
  ``pip`` or ``dask``, are skipped). ``rampc emulate …`` starts in the background and
  its pseudo-terminal replaces ``/dev/pts/N`` in the following lines;
- in a table row: an inline ``rampc …`` span; ``RUN`` is a run of the row's first
  scenario, ``SCENARIO`` its file and ``A``, ``B``, ``C`` … runs of the row's scenarios in
  order (names in backticks, ``*`` globbed against the shipped scenarios);
- in prose: an inline ``rampc …`` span with at least one argument and no placeholder
  (``…``, ``<…>``); a bare ``rampc compare`` is a mention, not a command.

Runs are shortened by a ``rampc`` wrapper first on PATH (:data:`WRAPPER`): ``--duration``
for ``run`` / ``sweep`` unless the command gives one, ``--rerun off`` for ``run`` unless it
names ``--rerun`` (Rerun is tested in tests/record/test_rerun_sink.py, tests/runner/test_run.py),
and at most two seeds per sweep. The wrapper hands the command to a warm server
(:data:`SERVER`), which forks a real process for it from an interpreter that has already
imported rampc (~1 s less a command). The README's first command, the main job, runs as a
user types it: the console script exec'd, in full, Rerun on.
The commands that only make sense with a real arm or a remote cluster are in
:data:`ALLOWED` with the reason; an entry that matches no README command fails the test.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
import tempfile
import textwrap
from dataclasses import dataclass
from pathlib import Path

import pytest

from conftest import ROOT, SCENARIOS

README = ROOT / "README.md"
SPREAD_OVER_WORKERS = True  # conftest: the items are independent, each may run on either worker
DURATION = "1.0"  # simulated seconds of every run the README starts (unless it gives one)

# Not run, with the reason (regex on the command text). Keep the list short and honest.
ALLOWED = {
    # moves the real arm (no backend.port: the U2D2's /dev/ttyUSB0)
    r"pincherx_reach_hw(\.yaml)? --armed$": "moves the real arm on /dev/ttyUSB0",
    # a sweep on a scheduler at the example address 10.0.0.5 on a private network
    r"--executor dask --address tcp://10\.0\.0\.5": "needs the README's example Dask cluster",
}

WRAPPER = textwrap.dedent("""\
    #!{python} -S
    \"\"\"rampc as the README types it, with shorter runs (tests/test_readme.py): started by the
    warm server (SERVER) listening at $RAMPC_README_SERVER, else exec'd.\"\"\"
    import json, os, re, signal, socket, sys
    real, args = {real!r}, sys.argv[1:]
    if os.environ.get("RAMPC_README_AS_TYPED") == "1":  # the console script, a fresh interpreter
        os.execv(real, [real, *args])
    words = [a for i, a in enumerate(args) if not a.startswith("-") and args[i - 1:i] != ["--plugin"]]
    cmd = words[0] if words else ""
    if cmd in ("run", "sweep") and "--help" not in args and "-h" not in args:
        if "--duration" not in args:
            args += ["--duration", "{duration}"]
        if cmd == "run" and not any(a == "--rerun" or a.startswith("--rerun=") for a in args):
            args += ["--rerun", "off"]
        if "--seeds" in args:
            i = args.index("--seeds") + 1
            m = re.fullmatch(r"(\\d+)\\.\\.(\\d+)", args[i])
            if m:
                a, b = int(m[1]), int(m[2])
                args[i] = f"{{a}}..{{min(b, a + 1)}}"
            else:
                args[i] = ",".join(args[i].split(",")[:2])
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    try:
        sock.connect(os.environ["RAMPC_README_SERVER"])
    except (KeyError, OSError):
        os.execv(real, [real, *args])
    msg = json.dumps({{"argv": [real, *args], "cwd": os.getcwd(), "env": dict(os.environ)}})
    socket.send_fds(sock, [msg.encode()], [0, 1, 2])
    pid = int(sock.recv(64))
    for s in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP, signal.SIGQUIT, signal.SIGUSR1, signal.SIGUSR2):
        signal.signal(s, lambda n, _f: os.kill(pid, n))
    how, _, code = sock.recv(64).decode().partition(" ")
    if how == "signal":
        signal.signal(int(code), signal.SIG_DFL)
        os.kill(os.getpid(), int(code))
    sys.exit(int(code) if how == "exit" else 70)
""")

# The warm server: one interpreter that has imported what every command imports, forking a
# child per wrapper call (a real process: the caller's argv, cwd, environment and stdin/out/err,
# its own exit status or signal, signals forwarded by the wrapper). The child runs the rampc
# console script as __main__, as the interpreter would; it saves each call ~1 s of imports.
SERVER = textwrap.dedent("""\
    import ctypes, gc, importlib, json, os, runpy, select, signal, socket, sys
    parent, path, log, preload = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4:]
    for m in preload:
        importlib.import_module(m)
    srv = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    srv.bind(path)
    srv.listen(64)
    rd, wr = os.pipe()
    os.set_blocking(rd, False)
    os.set_blocking(wr, False)
    signal.set_wakeup_fd(wr)
    signal.signal(signal.SIGCHLD, lambda *_: None)
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    ctypes.CDLL(None).prctl(1, int(signal.SIGTERM), 0, 0, 0)  # PR_SET_PDEATHSIG: ends with its pytest
    if os.getppid() != int(parent):
        stop.append(1)
    children, orphans = {}, set()  # pid -> the wrapper's connection; pids whose wrapper is gone


    def child(conn, fds, req):
        signal.set_wakeup_fd(-1)
        signal.signal(signal.SIGCHLD, signal.SIG_DFL)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        for c in (srv, conn, *(c for c, _ in children.values())):
            c.close()
        os.close(rd)
        os.close(wr)
        for i, fd in enumerate(fds):
            os.dup2(fd, i)
            os.close(fd)
        enc = sys.stdout.encoding
        sys.stdin = sys.__stdin__ = open(0, encoding=enc, closefd=False)
        sys.stdout = sys.__stdout__ = open(1, "w", buffering=1 if os.isatty(1) else -1, encoding=enc,
                                          closefd=False)
        sys.stderr = sys.__stderr__ = open(2, "w", buffering=1, encoding=enc, errors="backslashreplace",
                                          closefd=False)
        os.chdir(req["cwd"])
        os.environ.clear()
        os.environ.update(req["env"])
        sys.argv = req["argv"]
        runpy.run_path(req["argv"][0], run_name="__main__")
        raise SystemExit(0)


    gc.freeze()  # the preloaded objects: never collected, so a child does not touch (copy) their pages
    print("ready", flush=True)
    while not stop:
        ready, _, _ = select.select([srv, rd, *(c for p, (c, _) in children.items() if p not in orphans)], [], [])
        if srv in ready:
            conn, _ = srv.accept()
            msg, fds, _, _ = socket.recv_fds(conn, 1 << 20, 3)
            req = json.loads(msg)
            pid = os.fork()
            if pid == 0:
                child(conn, fds, req)
            for fd in fds:
                os.close(fd)
            conn.send(str(pid).encode())
            children[pid] = conn, req["argv"][1:]
        for pid, (conn, _) in list(children.items()):
            if conn in ready and pid not in orphans:  # the wrapper died: so does its command
                orphans.add(pid)
                os.kill(pid, signal.SIGTERM)
        if rd in ready:
            try:
                while os.read(rd, 512):
                    pass
            except BlockingIOError:
                pass
            while children:
                pid, status, use = os.wait4(-1, os.WNOHANG)
                if pid == 0:
                    break
                conn, argv = children.pop(pid)
                orphans.discard(pid)
                code = os.waitstatus_to_exitcode(status)
                with open(log, "a") as f:  # what ran, its status and CPU seconds (with its children)
                    f.write(json.dumps([argv, code, round(use.ru_utime + use.ru_stime, 2)]) + "\\n")
                try:
                    conn.send((f"exit {code}" if code >= 0 else f"signal {-code}").encode())
                except OSError:
                    pass
                conn.close()
    for pid in children:
        os.kill(pid, signal.SIGTERM)
""")
# What every command imports (and the heavy libraries most import), once, in the server.
PRELOAD = ("rampc_cli.cli", "rampc_cli.runner", "casadi", "scipy.integrate", "scipy.optimize", "matplotlib")


@dataclass
class Item:
    kind: str  # block | table | prose | python
    line: int  # 1-based line in README.md of the block / row / span
    commands: list[str]  # for a block: one bash line per README line
    context: list[str]  # table rows: the row's scenario names

    @property
    def id(self) -> str:
        return f"README.md:{self.line}:{self.kind}"


RAMPC = re.compile(r"^(?:\.venv/bin/)?rampc\s|^[A-Za-z_]\w*=\$\((?:\.venv/bin/)?rampc\s")
SPAN = re.compile(r"`([^`]+)`")
PLACEHOLDER = re.compile(r"…|<[^>]+>|\.\.\.")


def rampc_segments(line: str) -> list[str]:
    """The parts of one shell line that invoke rampc (``&&``-separated)."""
    return [s.strip().replace(".venv/bin/rampc", "rampc")
            for s in line.split("&&") if RAMPC.match(s.strip())]


def parse(text: str) -> list[Item]:
    items: list[Item] = []
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        line = lines[i]
        fence = re.match(r"^\s*```(\w*)", line)
        if fence:
            lang, start, body = fence[1], i + 1, []
            i += 1
            while i < len(lines) and not lines[i].strip().startswith("```"):
                body.append(lines[i])
                i += 1
            if lang == "python":
                code = "\n".join(body)
                if "rampc_cli" in code:
                    items.append(Item("python", start, [code], []))
            else:
                prompted = any(b.startswith("$ ") for b in body)
                cmds = []
                for b in body:
                    if prompted and not b.startswith("$ "):
                        continue
                    segs = rampc_segments(b[2:] if b.startswith("$ ") else b)
                    if segs:
                        cmds.append(" && ".join(segs))
                if cmds:
                    items.append(Item("block", start, cmds, []))
        elif line.lstrip().startswith("|"):
            spans = [s for s in SPAN.findall(line) if RAMPC.match(s + " ")]
            if spans:
                names = [s for s in SPAN.findall(line) if re.fullmatch(r"[a-z0-9_*]+", s)]
                for s in spans:
                    items.append(Item("table", i + 1, [s], names))
        else:
            for s in SPAN.findall(line):
                if RAMPC.match(s) and len(s.split()) >= 3 and not PLACEHOLDER.search(s):
                    items.append(Item("prose", i + 1, [s], []))
        i += 1
    return items


ITEMS = parse(README.read_text(encoding="utf-8"))


def allowed(command: str) -> str | None:
    return next((why for pat, why in ALLOWED.items() if re.search(pat, command.split("#")[0].strip())), None)


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    """The user's working directory: scenarios/ and examples/ as in a checkout, `rampc` the
    wrapper, served by the warm server (its calls listed in ``.bin/served.log``). Module
    scope: one per xdist worker, so the items of this file may run on any worker, in any order."""
    d = tmp_path_factory.mktemp("readme")
    (d / "scenarios").symlink_to(SCENARIOS)
    (d / "examples").symlink_to(ROOT / "examples")
    bindir = d / ".bin"
    bindir.mkdir()
    real = str(Path(sys.executable).parent / "rampc")
    assert Path(real).exists(), "the rampc console script is not installed (pip install -e .)"
    wrapper = bindir / "rampc"
    wrapper.write_text(WRAPPER.format(python=sys.executable, real=real, duration=DURATION))
    wrapper.chmod(0o755)
    (bindir / "server.py").write_text(SERVER)
    env = {**os.environ, "PATH": f"{bindir}{os.pathsep}{os.environ['PATH']}", "RAMPC_ARMED": "0"}
    env.pop("RAMPC_RERUN_ADDR", None)
    env.pop("RAMPC_README_AS_TYPED", None)
    sock = Path(tempfile.mkdtemp(prefix="rampc-readme-")) / "s"  # short: AF_UNIX paths ≤ 107 bytes
    server = subprocess.Popen([sys.executable, str(bindir / "server.py"), str(os.getpid()), str(sock),
                               str(bindir / "served.log"), *PRELOAD], cwd=d, env=env,
                              stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, text=True)
    try:
        assert server.stdout.readline().strip() == "ready", "the warm rampc server did not start"
        yield d, {**env, "RAMPC_README_SERVER": str(sock)}
    finally:
        server.terminate()
        server.wait(timeout=60)
        sock.unlink(missing_ok=True)
        sock.parent.rmdir()


def bash(script: str, cwd: Path, env: dict, timeout: int = 900) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", "-c", script], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)


EMULATOR_START = '''
__emu_log=$(mktemp); {cmd} > "$__emu_log" 2>/dev/null & __emu_pids="$__emu_pids $!"
echo "$!" >> "${{RAMPC_TEST_EMULATORS:-/dev/null}}"
EMU_PTY=""
for __i in $(seq 1200); do
  EMU_PTY=$(head -n 1 "$__emu_log" | grep -o '^/dev/pts/[0-9]*' || true)
  [ -n "$EMU_PTY" ] && break; kill -0 "$!" 2>/dev/null || break; sleep 0.05
done
[ -n "$EMU_PTY" ] || {{ echo "the emulator printed no pseudo-terminal" >&2; exit 97; }}
'''
EMULATOR_WAIT = 60.0  # s for a killed emulator to exit; returns as soon as it has (a margin for a loaded machine)


def is_emulator(pid: int) -> bool:
    """Whether process ``pid`` is running (not a zombie) and is a ``rampc emulate``."""
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[-1].split()[0]
    except OSError:
        return False
    return state != "Z" and any(a.endswith(b"rampc") for a in argv) and b"emulate" in argv


def wait_gone(pids: set[int], timeout: float = EMULATOR_WAIT) -> bool:
    """Whether every emulator in ``pids`` (the ones this test started) has exited within
    ``timeout``; a PID reused by another process counts as gone."""
    import time

    end = time.monotonic() + timeout
    while pids and time.monotonic() < end:
        pids = {p for p in pids if is_emulator(p)}
        if pids:
            time.sleep(0.05)
    return not {p for p in pids if is_emulator(p)}


def block_script(item: Item) -> str:
    # single quotes: the trap reads the pids when it fires, not when it is set
    out = ["set -e -o pipefail", "__emu_pids=''", "trap 'kill $__emu_pids 2>/dev/null || true' EXIT"]
    for k, cmd in enumerate(item.commands):
        out.append(f"echo '@@ {k}' >&2")
        why = allowed(cmd)
        if why:
            out.append(f": skipped, {shlex.quote(why)}")
            continue
        if re.match(r"^rampc emulate\b", cmd) and "--help" not in cmd:
            out.append(EMULATOR_START.format(cmd=cmd.split(" #")[0]))
            continue
        out.append(cmd.replace("/dev/pts/N", '"$EMU_PTY"'))
    return "\n".join(out)


def shipped_matching(names: list[str]) -> list[str]:
    import fnmatch

    stems = sorted(p.stem for p in SCENARIOS.glob("*.yaml"))
    return [s for n in names for s in stems if fnmatch.fnmatchcase(s, n)]


# A scenario's run for the table rows and commands that name its folder, made by the first
# item (on this worker, in this workdir) that needs it (scenario_run).
ROW_RUNS: dict[tuple[Path, str], str] = {}


def scenario_run(name: str, cwd: Path, env: dict, what: str) -> str:
    """A run of the shipped scenario ``name`` in this worker's workdir, made once and read by
    every item that needs one (rows and commands only read runs); ``what`` names the failure."""
    if (cwd, name) not in ROW_RUNS:
        proc = bash(f"rampc run scenarios/{name}.yaml -q --rerun off", cwd, env)
        assert proc.returncode == 0, f"{what}: {proc.stderr}"
        ROW_RUNS[cwd, name] = proc.stdout.strip().splitlines()[-1]
    return ROW_RUNS[cwd, name]


def row_command(item: Item, cwd: Path, env: dict) -> str:
    """The span with RUN / SCENARIO / A B C replaced by runs of the row's scenarios."""
    cmd = item.commands[0]
    scenarios = shipped_matching(item.context)
    tokens = cmd.split()
    needs_runs = [t for t in tokens if re.fullmatch(r"RUN|[A-H]", t)]
    runs: dict[str, str] = {}
    letters = sorted({t for t in needs_runs if t != "RUN"})
    wanted = {"RUN": scenarios[0]} if "RUN" in needs_runs else {}
    wanted.update({letter: scenarios[i] for i, letter in enumerate(letters)})
    for key, name in wanted.items():
        runs[key] = scenario_run(name, cwd, env, f"{item.id}: running {name} for {key}")
    out = [runs.get(t, t) for t in tokens]
    return " ".join(f"scenarios/{scenarios[0]}.yaml" if t == "SCENARIO" else t for t in out)


def ensure_scenario_runs(cmd: str, cwd: Path, env: dict, item: Item) -> None:
    """A command that names a shipped scenario's run folder (``runs/aircraft_nmpc``) gets a
    run in it first when this worker's workdir has none: the items may run in any order, on
    any worker, so none relies on another having made its runs."""
    stems = {p.stem for p in SCENARIOS.glob("*.yaml")}
    for name in re.findall(r"(?<![\w/])runs/(\w+)(?![\w/])", cmd):
        if name in stems and not any((cwd / "runs" / name).glob("*/manifest.json")):
            ROW_RUNS.pop((cwd, name), None)  # a run made before and since removed
            scenario_run(name, cwd, env, f"{item.id}: running {name} for runs/{name}")


def test_the_readme_has_commands_and_every_allowed_entry_is_used():
    kinds = {it.kind for it in ITEMS}
    assert {"block", "table"} <= kinds, "no rampc command found in README.md: is the parser broken?"
    every = [c for it in ITEMS if it.kind != "python" for c in it.commands]
    for pat in ALLOWED:
        assert any(re.search(pat, c.split("#")[0].strip()) for c in every), \
            f"ALLOWED entry {pat!r} matches no README command: remove it"


@pytest.mark.parametrize("item", ITEMS, ids=[it.id for it in ITEMS])
def test_readme_command_runs(item, workdir):
    cwd, env = workdir
    if item.kind == "python":
        proc = subprocess.run([sys.executable, "-c", item.commands[0]], cwd=cwd, env=env,
                              capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, f"{item.id}: the Python example failed:\n{proc.stderr[-3000:]}"
        return
    if item.kind == "block":
        if all(allowed(c) for c in item.commands):
            pytest.skip("; ".join(f"{c}: {allowed(c)}" for c in item.commands))
        started = cwd / f"emulators-{item.line}.pids"  # the PIDs this block started, only those
        started.write_text("")
        as_typed = {"RAMPC_README_AS_TYPED": "1"} if item is ITEMS[0] else {}
        proc = bash(block_script(item), cwd, {**env, "RAMPC_TEST_EMULATORS": str(started), **as_typed})
        pids = {int(p) for p in started.read_text().split()}
        assert wait_gone(pids), f"{item.id}: an emulator it started ({sorted(pids)}) outlived its block"
        if proc.returncode != 0:
            marks = re.findall(r"^@@ (\d+)$", proc.stderr, re.M)
            failed = item.commands[int(marks[-1])] if marks else "?"
            pytest.fail(f"{item.id}: `{failed}` exited {proc.returncode}:\n{proc.stderr[-3000:]}")
        return
    why = allowed(item.commands[0])
    if why:
        pytest.skip(f"{item.commands[0]}: {why}")
    cmd = row_command(item, cwd, env) if item.kind == "table" else item.commands[0]
    ensure_scenario_runs(cmd, cwd, env, item)
    proc = bash(cmd, cwd, env)
    assert proc.returncode == 0, f"{item.id}: `{cmd}` exited {proc.returncode}:\n{proc.stderr[-3000:]}"
    if "--out" in cmd or "--plot" in cmd:  # a file asked for is a file
        flag = "--out" if "--out" in cmd else "--plot"
        target = cwd / cmd.split(flag, 1)[1].split()[0]
        if target.suffix == ".png":
            assert not target.is_dir(), f"{item.id}: {target.name} is a directory"


def test_a_failing_readme_command_fails_the_test(workdir):
    """The harness itself: a README with a broken command is caught, at the right line."""
    cwd, env = workdir
    items = parse("text\n\n```bash\nrampc list\nrampc frobnicate now\n```\n| a | `rampc figure sigma RUN` | `poly2_eampc` |\n")
    block = next(it for it in items if it.kind == "block")
    proc = bash(block_script(block), cwd, env)
    assert proc.returncode != 0
    assert re.findall(r"^@@ (\d+)$", proc.stderr, re.M)[-1] == "1"  # the second line failed
    table = next(it for it in items if it.kind == "table")
    assert table.context == ["poly2_eampc"] and table.commands == ["rampc figure sigma RUN"]


def test_only_the_emulators_a_block_started_are_counted(workdir):
    """Another ``rampc emulate`` on the machine (another user's, running all along) is
    neither counted against the block nor touched: the block's pid file names exactly the
    emulator it started, gone when the block ends."""
    cwd, env = workdir
    foreign = subprocess.Popen([str(cwd / ".bin" / "rampc"), "emulate", "pincherx"], cwd=cwd, env=env,
                               stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        assert foreign.stdout.readline().startswith("/dev/pts/")
        block = next(it for it in parse("```bash\nrampc emulate pincherx\nrampc list\n```\n"))
        started = cwd / "harness.pids"
        started.write_text("")
        proc = bash(block_script(block), cwd, {**env, "RAMPC_TEST_EMULATORS": str(started)})
        assert proc.returncode == 0, proc.stderr
        pids = {int(p) for p in started.read_text().split()}
        assert len(pids) == 1 and foreign.pid not in pids
        assert wait_gone(pids)
        assert is_emulator(foreign.pid) and not wait_gone({foreign.pid}, timeout=0.0)
    finally:
        foreign.terminate()
        foreign.wait(timeout=60)


def test_a_served_command_is_a_process_of_its_own(workdir):
    """The warm server runs what the wrapper hands it as the user's shell would: in the
    caller's directory and environment, its output on the caller's stdout/stderr, its exit
    status the caller's (one line of ``served.log`` each); the README's first command is the
    console script exec'd as typed (no shorter run, Rerun on)."""
    cwd, env = workdir
    log = cwd / ".bin" / "served.log"
    proc = bash("mkdir -p sub && cd sub && rampc init t --plant ode && test -f t.yaml && "
                "RAMPC_RERUN_ADDR=nonsense rampc run ../scenarios/poly2_nmpc.yaml", cwd, env)
    assert proc.returncode == 2 and "error: --rerun-addr: Rerun address 'nonsense'" in proc.stderr, proc.stderr
    served = [json.loads(line) for line in log.read_text().splitlines()]
    assert [["init", "t", "--plant", "ode"], 0] in [s[:2] for s in served]
    assert [["run", "../scenarios/poly2_nmpc.yaml", "--duration", DURATION, "--rerun", "off"], 2] in \
        [s[:2] for s in served]
    assert ITEMS[0].commands == ["rampc run scenarios/pincherx_reach.yaml"], "the README's first command moved"
    proc = bash("rampc unserved", cwd, {**env, "RAMPC_README_AS_TYPED": "1"})
    assert proc.returncode == 2 and "no command 'unserved'" in proc.stderr
    assert "unserved" not in log.read_text()  # exec'd, not served
