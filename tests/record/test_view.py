"""`rampc view`: a saved run's MCAP streamed through the Rerun sink gives the recording the
live run made (read back from both .rrd files), also for a run made with --rerun off."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner

from rampc_cli.api import open_run
from rampc_cli.cli import cli
from rampc_cli.record.rerun_read import read_scalar_series, read_text_log


def run(tmp_path, *args):
    res = CliRunner().invoke(cli, ["run", "aircraft_ampc", "--duration", "2", "-q", "--out",
                                   str(tmp_path), *args])
    assert res.exit_code == 0, res.output
    from pathlib import Path

    return Path(res.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_the_view_of_a_saved_run_equals_its_live_recording(tmp_path):
    live = run(tmp_path, "--rerun", "save")
    out = tmp_path / "view.rrd"
    res = CliRunner().invoke(cli, ["view", str(live), "--save", str(out)])
    assert res.exit_code == 0, res.output
    assert "messages of" in res.output and out.exists()
    for entity in ("/plant/y", "/plant/u", "/truth/x", "/controller/cost", "/estimator/sigma_hat"):
        t_live, v_live = read_scalar_series(live / "recording.rrd", entity)
        t_view, v_view = read_scalar_series(out, entity)
        assert len(t_live) > 10, entity
        assert np.array_equal(t_live, t_view) and np.array_equal(v_live, v_view), entity
    assert read_text_log(out, "/controller/event") == read_text_log(live / "recording.rrd", "/controller/event")


def test_a_run_made_without_rerun_can_be_viewed_and_no_viewer_is_one_line(tmp_path, monkeypatch):
    quiet = run(tmp_path, "--rerun", "off")
    assert not (quiet / "recording.rrd").exists()
    res = CliRunner().invoke(cli, ["view", str(quiet), "--save", str(tmp_path / "q.rrd")])
    assert res.exit_code == 0, res.output
    t, y = read_scalar_series(tmp_path / "q.rrd", "/plant/y")
    t_log, y_log = open_run(quiet).series("/plant/y", "y")
    assert np.array_equal(y, y_log) and np.allclose(t, t_log, rtol=0, atol=1e-9)
    monkeypatch.setenv("RAMPC_RERUN_ADDR", "127.0.0.1:9")  # nothing listens on the discard port
    res = CliRunner().invoke(cli, ["view", str(quiet)])
    assert res.exit_code == 1 and res.output.count("\n") == 1 and "no Rerun viewer listens" in res.output
