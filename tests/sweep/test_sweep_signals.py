"""``rampc sweep`` in a process that goes on afterwards (an embedding program, a test runner)
leaves its signal handlers as it found them."""

import signal

from conftest import SCENARIOS, rampc_in_process


def test_an_in_process_sweep_restores_the_sigterm_handler(tmp_path):
    def mine(signum, frame):
        raise AssertionError("not called")

    before = signal.signal(signal.SIGTERM, mine)
    try:
        res = rampc_in_process("sweep", SCENARIOS / "aircraft_nmpc.yaml", "--seeds", "0", "--duration",
                               "0.3", "--workers", "1", "--log", "summary", "--out", tmp_path, "-q")
        assert res.returncode == 0, res.stderr
        assert signal.getsignal(signal.SIGTERM) is mine
    finally:
        signal.signal(signal.SIGTERM, before)
