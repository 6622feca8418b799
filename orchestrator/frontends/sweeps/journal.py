"""A sweep's journal, ``<out>/<name>.journal.jsonl``: each finished run, appended as it arrives.

The first line names the sweep (its spec hash, number of runs and name); each further
line is one run's result (JSON). The journal stays until every run of the sweep has a
result; ``--resume`` reads it and runs exactly the runs it lacks. A line cut short by an
interruption is ignored (its run is run again).
"""

import json
import math
import os

import numpy as np

from antenna_testbed.orchestrator.engine.errors import InputFileError, UsageError
from antenna_testbed.orchestrator.engine.export import open_no_follow

FORMAT = 1


def json_default(x):
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, complex):
        return [x.real, x.imag]
    return str(x)


class Journal:
    def __init__(self, path, spec_hash, runs, name):
        self.path, self.spec_hash, self.runs, self.name = path, spec_hash, runs, name
        self._file = None

    def exists(self):
        return self.path.is_file()

    def header(self):
        return {"journal": FORMAT, "spec_hash": self.spec_hash, "runs": self.runs, "name": self.name}

    def read(self):
        """{index: result} of the runs the journal holds; InputFileError if it is another sweep's."""
        if not self.path.is_file():
            raise UsageError(f"--resume: nothing to resume, {self.path} not found (a sweep that finished "
                             "leaves no journal); allowed: --resume after an interrupted or incomplete sweep")
        try:
            with open(self.path, encoding="utf-8") as f:
                lines = [line for line in f if line.strip()]
        except (OSError, UnicodeDecodeError) as err:
            raise InputFileError(f"--resume: {self.path} cannot be read ({getattr(err, 'strerror', None) or err})") \
                from None
        try:
            header = json.loads(lines[0]) if lines else {}
        except json.JSONDecodeError:
            header = {}
        if not isinstance(header, dict) or header.get("spec_hash") != self.spec_hash:
            theirs = header.get("spec_hash") if isinstance(header, dict) else None
            raise InputFileError(
                f"--resume: {self.path} belongs to another sweep (spec hash {theirs or 'unknown'}, this one "
                f"{self.spec_hash}: another scenario, values or runs); allowed: the spec and options that "
                "started it, or --force without --resume to start over")
        done = {}
        for line in lines[1:]:
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue        # a line cut by the interruption: that run is run again
            # (so is a record that is not one: no index, another status, metrics that are no mapping)
            if isinstance(rec, dict) and isinstance(rec.get("index"), int) and 0 <= rec["index"] < self.runs \
                    and rec.get("status") in ("ok", "failed") and isinstance(rec.get("metrics", {}), dict):
                rec["metrics"] = {k: (math.nan if v is None else v) for k, v in rec.get("metrics", {}).items()}
                done[rec["index"]] = rec
        return done

    def open(self, fresh):
        """Start appending (a fresh journal gets its header first)."""
        if fresh or not self.path.is_file():
            fd = open_no_follow(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(json.dumps(self.header()) + "\n")
        self._file = os.fdopen(open_no_follow(self.path, os.O_WRONLY | os.O_APPEND), "a", encoding="utf-8")
        return self

    def append(self, result):
        self._file.write(json.dumps(result, default=json_default) + "\n")
        self._file.flush()

    def close(self):
        if self._file is not None:
            self._file.close()
            self._file = None

    def remove(self):
        self.close()
        self.path.unlink(missing_ok=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
