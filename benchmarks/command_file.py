"""Time and peak memory of reading a command file of the largest size allowed (32 MiB), old against new.

    python -m antenna_testbed.benchmarks.command_file                  # a 32 MiB CSV, 1.8 million rows
    python -m antenna_testbed.benchmarks.command_file --forms all      # every form below
    python -m antenna_testbed.benchmarks.command_file --old-rev 730652d   # against git's reader at that commit

Writes the file (just under ``command_file.MAX_BYTES``) into a temporary folder, then reads it
in a child process of its own for each reader: ``command_file.read`` (new) and the row-by-row
``command_file._read_rowwise`` (old; with ``--old-rev REV``, ``read`` of
``orchestrator/engine/command_file.py`` as git holds it at REV, loaded from a temporary file). It
prints the wall time of the read, the child's peak resident memory (its VmHWM; the
interpreter and numpy alone are given too) and, in a second child, the peak of the read's
allocations (``tracemalloc``), with the ratios new/old. Every read must give the same arrays,
bit for bit, or the benchmark fails.

Forms (``--forms``): ``csv`` (``time (s),position (deg)`` then ``0.005,0.017453``),
``excel`` (semicolons, decimal commas, CRLF, a header with units), ``quoted`` (every cell in
double quotes), ``repr`` (17 digits, Python's repr: numpy's fromstring converts them),
``odd`` (a no-break space after each value: every line is read by the row-by-row code).
"""

import argparse
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

from antenna_testbed.orchestrator.engine.command_file import MAX_BYTES
from antenna_testbed.orchestrator.engine.display import plain

FORMS = ("csv", "excel", "quoted", "repr", "odd")

_CHILD = r"""
import hashlib, importlib.util, json, resource, sys, time
mode, reader, path = sys.argv[1:4]
if reader.startswith("file:"):
    spec = importlib.util.spec_from_file_location("command_file_old", reader[5:])
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    read = module.read
else:
    from antenna_testbed.orchestrator import command_file
    read = getattr(command_file, reader)
import numpy
def peak_mb():
    # this process's own high-water mark (ru_maxrss on Linux keeps the parent's across fork and exec)
    try:
        with open("/proc/self/status") as f:
            return next(int(l.split()[1]) for l in f if l.startswith("VmHWM:")) / 1024
    except (OSError, StopIteration):
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024 / (1024 if sys.platform == "darwin" else 1)
base = peak_mb()
if mode == "tracemalloc":
    import tracemalloc
    tracemalloc.start()
t0 = time.perf_counter()
times, values = read(path)
wall = time.perf_counter() - t0
out = {"wall_s": wall, "rows": len(times)}
if mode == "tracemalloc":
    out["traced_peak_mb"] = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
else:
    out["base_mb"] = base
    out["peak_mb"] = peak_mb()
out["digest"] = hashlib.sha256(times.tobytes() + values.tobytes()).hexdigest()
print(json.dumps(out))
"""


def write_file(path, form, limit):
    """A command file of ``form`` just under ``limit`` bytes: a row every 5 ms, a slow sine in degrees."""
    header = {"csv": "time (s),position (deg)\n", "excel": "Zeit [s];Winkel [deg]\r\n", "quoted": '"time","position"\n',
              "repr": "time,position\n", "odd": "time,position\n"}[form]
    with path.open("wb") as f:
        return _write_rows(f, form, header, limit)


def _write_rows(f, form, header, limit):
    f.write(header.encode())
    batch, size, i = [], len(header), 0
    while True:
        t, v = i * 0.005, 10.0 * math.sin(i * 1e-4)
        if form == "csv":
            row = f"{t:.3f},{v:.6f}\n"
        elif form == "excel":
            row = f"{t:.3f};{v:.6f}\r\n".replace(".", ",")
        elif form == "quoted":
            row = f'"{t:.3f}","{v:.6f}"\n'
        elif form == "repr":
            row = f"{t!r},{v + 1e-9!r}\n"
        else:
            row = f"{t:.3f},{v:.6f}\u00a0\n"
        if size + len(row.encode()) > limit:
            break
        batch.append(row)
        size += len(row.encode())
        i += 1
        if len(batch) == 10000:
            f.write("".join(batch).encode())
            batch = []
    f.write("".join(batch).encode())
    return i


def measure(reader, path, tracemalloc=True):
    """{wall_s, rows, digest, base_mb, peak_mb[, traced_peak_mb]} of one read in a child process."""
    def child(mode):
        proc = subprocess.run([sys.executable, "-c", _CHILD, mode, reader, str(path)], capture_output=True, text=True)
        if proc.returncode != 0:
            raise SystemExit(f"reading {path} with {reader} failed: {proc.stderr.strip()[-800:]}")
        return json.loads(proc.stdout.splitlines()[-1])

    out = child("rss")
    if tracemalloc:
        out["traced_peak_mb"] = child("tracemalloc")["traced_peak_mb"]
    return out


def old_reader(rev, folder):
    """The reader to compare with: the row-by-row one, or git's ``read`` at ``rev`` as a file."""
    if not rev:
        return "_read_rowwise", "command_file._read_rowwise"
    source = subprocess.run(["git", "show", f"{rev}:orchestrator/engine/command_file.py"], capture_output=True, text=True,
                            cwd=Path(__file__).resolve().parent.parent)
    if source.returncode != 0:
        raise SystemExit(f"git show {rev}:orchestrator/engine/command_file.py: {source.stderr.strip()}")
    path = Path(folder) / f"command_file_{rev}.py"
    path.write_text(source.stdout)
    return f"file:{path}", f"read at {rev}"


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m antenna_testbed.benchmarks.command_file", description=plain(__doc__),
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--forms", default="csv", help=f"comma-separated, of {', '.join(FORMS)}, or 'all' (default csv)")
    ap.add_argument("--size", type=float, default=MAX_BYTES / 2**20, help="MiB of the file (default: the largest allowed)")
    ap.add_argument("--old-rev", default=None, help="compare with git's command_file.read at this commit")
    ap.add_argument("--no-tracemalloc", action="store_true", help="skip the second child of each read")
    ap.add_argument("--json", default=None, help="also write the figures to this file")
    args = ap.parse_args(argv)
    forms = FORMS if args.forms == "all" else tuple(args.forms.split(","))
    unknown = [f for f in forms if f not in FORMS]
    if unknown:
        ap.error(f"unknown form {unknown[0]!r}; allowed: {', '.join(FORMS)}, all")
    report = {}
    with tempfile.TemporaryDirectory(prefix="testbed_command_file_") as tmp:
        old, old_name = old_reader(args.old_rev, tmp)
        for form in forms:
            path = Path(tmp) / f"{form}.csv"
            rows = write_file(path, form, int(args.size * 2**20))
            print(f"{form}: {path.stat().st_size / 2**20:.1f} MiB, {rows} rows", flush=True)
            new_m = measure("read", path, not args.no_tracemalloc)
            old_m = measure(old, path, not args.no_tracemalloc)
            if new_m["digest"] != old_m["digest"] or new_m["rows"] != old_m["rows"]:
                raise SystemExit(f"{form}: read and {old_name} differ ({new_m['rows']} and {old_m['rows']} rows)")
            for name, m in ((old_name, old_m), ("command_file.read", new_m)):
                traced = f", traced peak {m['traced_peak_mb']:.1f} MB" if "traced_peak_mb" in m else ""
                print(f"  {name:28s} {m['wall_s']:7.3f} s, peak RSS {m['peak_mb']:6.1f} MB (interpreter and numpy "
                      f"{m['base_mb']:.1f} MB){traced}")
            ratio = {"wall": new_m["wall_s"] / old_m["wall_s"], "peak_rss": new_m["peak_mb"] / old_m["peak_mb"]}
            if "traced_peak_mb" in new_m:
                ratio["traced_peak"] = new_m["traced_peak_mb"] / old_m["traced_peak_mb"]
            print("  new/old: " + ", ".join(f"{k} {v:.3f}" for k, v in ratio.items()) + "  (same arrays, bit for bit)")
            report[form] = {"rows": rows, "bytes": path.stat().st_size, "old": {"reader": old_name, **old_m},
                            "new": new_m, "new_over_old": ratio}
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
