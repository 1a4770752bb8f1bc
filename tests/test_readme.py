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
for ``run`` / ``sweep`` unless the command gives one, and at most two seeds per sweep.
The commands that only make sense with a real arm or a remote cluster are in
:data:`ALLOWED` with the reason; an entry that matches no README command fails the test.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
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

WRAPPER = textwrap.dedent('''\
    #!{python}
    """rampc as the README types it, with shorter runs (tests/test_readme.py)."""
    import os, re, sys
    args = sys.argv[1:]
    cmd = next((a for a in args if not a.startswith("-")), "")
    if cmd in ("run", "sweep") and "--help" not in args and "-h" not in args:
        if "--duration" not in args:
            args += ["--duration", "{duration}"]
        if "--seeds" in args:
            i = args.index("--seeds") + 1
            m = re.fullmatch(r"(\\d+)\\.\\.(\\d+)", args[i])
            if m:
                a, b = int(m[1]), int(m[2])
                args[i] = f"{{a}}..{{min(b, a + 1)}}"
            else:
                args[i] = ",".join(args[i].split(",")[:2])
    os.execv({real!r}, [{real!r}, *args])
''')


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
    """The user's working directory: scenarios/ and examples/ as in a checkout, `rampc` the wrapper."""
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
    env = {**os.environ, "PATH": f"{bindir}{os.pathsep}{os.environ['PATH']}", "RAMPC_ARMED": "0"}
    env.pop("RAMPC_RERUN_ADDR", None)
    return d, env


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
        proc = bash(f"rampc run scenarios/{name}.yaml -q --rerun off", cwd, env)
        assert proc.returncode == 0, f"{item.id}: running {name} for {key}: {proc.stderr}"
        runs[key] = proc.stdout.strip().splitlines()[-1]
    out = [runs.get(t, t) for t in tokens]
    return " ".join(f"scenarios/{scenarios[0]}.yaml" if t == "SCENARIO" else t for t in out)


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
        proc = bash(block_script(item), cwd, {**env, "RAMPC_TEST_EMULATORS": str(started)})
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
