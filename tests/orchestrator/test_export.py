"""Result files: streamed, committed as a pair, never half-written, never mixed, never lost."""

import errno
import json

import numpy as np
import pandas as pd
import pytest

from antenna_testbed.orchestrator.engine import export
from antenna_testbed.orchestrator.engine.errors import ExportError

COLUMNS = ["Plant.antenna_position", "RateLoop.torque_command"]
META = {"Plant.antenna_position": dict(unit="rad", display_unit="deg", factor=180 / np.pi, offset=0.0,
                                       description="Antenna"),
        "RateLoop.torque_command": dict(unit="N.m", display_unit="N.m", factor=1.0, offset=0.0, description="T")}
INPUTS = {"position_command": ("PositionController.position_command", "rad", "deg", 180 / np.pi, "Command")}


def chunks(n, size):
    for start in range(0, n, size):
        k = np.arange(start, min(n, start + size))
        yield k * 0.005, np.column_stack([k * 1e-4, -k * 1e-3]), {"position_command": np.full(len(k), 0.01)}


def test_chunks_stream_into_one_file_with_time_on_the_grid(tmp_path):
    with export.ResultWriter(tmp_path, "r", COLUMNS, META, INPUTS) as w:
        for c in chunks(10001, 4096):
            w.write(*c)
        path = w.commit({"master": "gauss-seidel"})
    df = pd.read_csv(path)
    assert len(df) == 10001 and list(df.columns) == ["time", "PositionController.position_command"] + COLUMNS
    assert df.time.iloc[3] == 0.015 and path.read_text().splitlines()[4].startswith("0.015,")
    assert df["Plant.antenna_position"].iloc[-1] == pytest.approx(10000 * 1e-4 * 180 / np.pi, rel=1e-15)
    side = json.loads((tmp_path / "r.json").read_text())
    assert side["samples"] == 10001 and side["columns"]["Plant.antenna_position"]["unit"] == "deg"
    assert "partial" not in side["settings"]


def test_a_full_disk_is_one_clear_error_and_the_earlier_result_stays(tmp_path, monkeypatch):
    (tmp_path / "r.csv").write_text("earlier\n")
    (tmp_path / "r.json").write_text("{}\n")
    w = export.ResultWriter(tmp_path, "r", COLUMNS, META, INPUTS, force=True)
    real = export.ResultWriter._write_csv

    def full(self, block):
        if self.rows > 4000:
            raise OSError(errno.ENOSPC, "No space left on device")
        real(self, block)
    monkeypatch.setattr(export.ResultWriter, "_write_csv", full)
    with pytest.raises(ExportError, match="no space left on device; nothing was written and existing results are "
                                          "unchanged"):
        for c in chunks(10001, 4096):
            w.write(*c)
    assert (tmp_path / "r.csv").read_text() == "earlier\n" and (tmp_path / "r.json").read_text() == "{}\n"
    assert not list(tmp_path.glob(".*.part"))
    with export.ResultWriter(tmp_path, "other", COLUMNS, META) as w2:    # and the folder's lock was released
        w2.commit({})


def test_an_aborted_writer_leaves_the_folder_as_it_was(tmp_path):
    before = set(tmp_path.iterdir())
    with pytest.raises(RuntimeError):
        with export.ResultWriter(tmp_path, "r", COLUMNS, META) as w:
            w.write(*next(chunks(10, 10)))
            raise RuntimeError("the run failed")
    assert {p for p in tmp_path.iterdir() if p.name != export.LOCK} == {p for p in before if p.name != export.LOCK}


def test_two_writers_of_one_process_into_one_folder_share_its_lock_but_not_their_files(tmp_path):
    with export.ResultWriter(tmp_path, "a", COLUMNS, META) as a, export.ResultWriter(tmp_path, "b", COLUMNS, META) as b:
        a.write(*next(chunks(5, 5)))
        b.write(*next(chunks(7, 7)))
        a.commit({})
        b.commit({})
    assert len(pd.read_csv(tmp_path / "a.csv")) == 5 and len(pd.read_csv(tmp_path / "b.csv")) == 7


def test_parquet_streams_too(tmp_path):
    with export.ResultWriter(tmp_path, "r", COLUMNS, META, INPUTS, fmt="parquet") as w:
        for c in chunks(9000, 4096):
            w.write(*c)
        path = w.commit({})
    df = pd.read_parquet(path)
    assert len(df) == 9000 and df.time.iloc[-1] == pytest.approx(8999 * 0.005)


def test_an_unknown_format_is_refused(tmp_path):
    with pytest.raises(ExportError, match="result format 'xlsx' is not allowed; allowed: csv, parquet"):
        export.ResultWriter(tmp_path, "r", COLUMNS, META, fmt="xlsx")
