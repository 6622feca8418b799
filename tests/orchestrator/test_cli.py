"""The testbed command: scenarios end to end, and bad input refused with a clear message."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from antenna_testbed.orchestrator.frontends.cli import main

ENCODER = 0.0025  # deg, the default encoder resolution


@pytest.fixture
def cli(fmus_dir, tmp_path, capsys):
    def call(*argv):
        code = main(["--fmus", str(fmus_dir), *argv])
        out = capsys.readouterr()
        return code, out.out, out.err
    return call


def run(cli, tmp_path, *argv):
    code, out, err = cli("run", *argv, "--out", str(tmp_path), "--quiet")
    assert code == 0, err
    path = Path(out.split("\n")[0].split()[1])               # "wrote <csv> and <json>"
    return pd.read_csv(path), json.loads(path.with_suffix(".json").read_text())


def settling_time(t, y, target, band):
    outside = (abs(y - target) > band).to_numpy().nonzero()[0]
    return t.iloc[outside[-1] + 1] if len(outside) else t.iloc[0]


def test_small_step_settles_below_the_encoder_resolution(cli, tmp_path):
    df, meta = run(cli, tmp_path, "small-step")
    y = df["Plant.antenna_position"]
    # settled: within one encoder count (0.0025 deg) of the 0.02 deg command, and staying there
    assert settling_time(df.time, y, 0.02, ENCODER) < 1.5
    assert abs(y.iloc[-1] - 0.02) < ENCODER
    assert meta["columns"]["Plant.antenna_position"]["unit"] == "deg"
    assert meta["settings"]["master"] == "gauss-seidel"
    assert set(meta["settings"]["fmu_guids"]) == {"Plant", "RateLoop", "PositionController", "Backlash"}
    assert meta["settings"]["parameters"]["PositionController"]["v_max"] == {"value": pytest.approx(1.4), "unit": "deg/s"}


def test_large_step_respects_rate_and_acceleration_limits_without_overshoot(cli, tmp_path):
    df, _ = run(cli, tmp_path, "large-step")
    rate = df["Plant.antenna_rate"]
    acc = rate.diff() / df.time.diff()
    assert rate.abs().max() <= 1.4 * (1 + 1e-6)
    assert acc.abs().max() <= 1.4 * (1 + 1e-6)
    assert df["Plant.antenna_position"].max() - 10.0 < ENCODER
    assert abs(df["Plant.antenna_position"].iloc[-1] - 10.0) < ENCODER


@pytest.mark.parametrize("name,rate", [("rate-offset-5", 0.005), ("rate-offset-100", 0.1)])
def test_rate_offsets_leave_no_steady_state_error(cli, tmp_path, name, rate):
    df, _ = run(cli, tmp_path, name, "--set", "Plant.encoder_resolution=0")
    err = df["PositionController.position_command"] - df["Plant.antenna_position"]
    assert err[df.time > 8.0].abs().max() < 1e-6  # deg, i.e. 0.001 mdeg
    assert err.abs().max() > 1e-5  # there was a transient error to remove
    df, _ = run(cli, tmp_path, name, "--force")
    servo = df["PositionController.position_command"] - df["Plant.encoder_position"]
    assert servo[df.time > 8.0].abs().max() < ENCODER


def test_command_file_drives_the_position_command(cli, tmp_path):
    path = tmp_path / "cmd.csv"
    path.write_text("time,position\n0,0\n1,0.1\n2,0.1\n")
    df, _ = run(cli, tmp_path, "command", str(path))
    assert df.time.iloc[-1] == pytest.approx(2.0)
    assert df["PositionController.position_command"].iloc[100] == pytest.approx(0.05)  # t = 0.5 s
    assert abs(df["Plant.antenna_position"].iloc[-1] - 0.1) < ENCODER


def test_existing_results_are_not_overwritten_without_force(cli, tmp_path):
    run(cli, tmp_path, "small-step", "--stop-time", "0.1")
    before = (tmp_path / "small-step.csv").read_bytes()
    code, _, err = cli("run", "small-step", "--stop-time", "0.2", "--out", str(tmp_path), "--quiet")
    assert code == 2 and "already exist" in err and "--force" in err
    assert (tmp_path / "small-step.csv").read_bytes() == before
    code, _, _ = cli("run", "small-step", "--stop-time", "0.2", "--out", str(tmp_path), "--quiet", "--force")
    assert code == 0 and (tmp_path / "small-step.csv").read_bytes() != before


@pytest.mark.parametrize("argv,message", [
    (["run", "medium-step"], "unknown scenario 'medium-step'; allowed: small-step, large-step"),
    (["run", "small-step", "--set", "Plnt.k_t=1"], "unknown component 'Plnt'; allowed: Plant, RateLoop"),
    (["run", "small-step", "--set", "RateLoop.kp=1"], "unknown parameter 'kp' of RateLoop; allowed: k_rate, k_rp"),
    (["run", "small-step", "--set", "RateLoop.k_rate=fast"], "'fast' is not a number"),
    (["run", "small-step", "--set", "RateLoop.k_rate=nan"], "'nan' is not finite"),
    (["run", "small-step", "--set", "Backlash.countertorque_ratio=0.3"], "0.3 1 is out of range; allowed: 0 to 0.15"),
    (["run", "small-step", "--set", "Plant.encoder_resolution=-1"], "-1 deg is out of range; allowed: 0 to 1 deg"),
    (["run", "small-step", "--set", "Backlash.mode=3"], "Backlash.mode = 3 1 is out of range; allowed: 1 to 2"),
    (["run", "small-step", "--set", "k_rate=1"], "expected COMPONENT.PARAM=VALUE"),
    (["run", "small-step", "--stop-time", "-1"], "--stop-time -1.0 must be a positive number"),
    (["run", "small-step", "--stop-time", "0.0123"], "must be a positive whole multiple of the 0.005 s step"),
    (["run", "command"], "run command needs a FILE.csv"),
    (["run", "command", "/nonexistent/cmd.csv"], "command file /nonexistent/cmd.csv not found"),
])
def test_bad_arguments_are_refused_with_a_clear_message(cli, tmp_path, argv, message):
    code, _, err = cli(*argv, "--out", str(tmp_path), "--quiet")
    assert code == 2
    assert message in err
    assert "Traceback" not in err
    assert not list(tmp_path.glob("*.csv")), "a refused run wrote a result"


@pytest.mark.parametrize("rows,message", [
    ("time,value\n0,0\n1\n", "line 3: 1 value; expected 2: time (s), value (deg)"),
    ("0,0\n1,abc\n", "line 2: '1, abc' is not a time and a value"),
    ("0,0\n2,1\n1,1\n", "line 3: time 1 comes before the previous row's 2"),
    ("0,0\n1,inf\n", "is not finite"),
    ("time,value\n", "has no rows"),
])
def test_bad_command_files_are_refused(cli, tmp_path, rows, message):
    path = tmp_path / "bad.csv"
    path.write_text(rows)
    code, _, err = cli("run", "command", str(path), "--out", str(tmp_path / "out"), "--quiet")
    assert code == 2 and message in err
    assert not (tmp_path / "out" / "bad.csv").exists()


def test_missing_and_corrupt_system_files_are_reported(tmp_path, capsys):
    code = main(["--fmus", str(tmp_path), "run", "small-step", "--out", str(tmp_path / "r"), "--quiet"])
    assert code == 2 and f"no system package at {tmp_path.resolve() / 'testbed.ssp'}" in capsys.readouterr().err
    (tmp_path / "testbed.ssp").write_bytes(b"not a zip file")
    code = main(["--fmus", str(tmp_path), "run", "small-step", "--out", str(tmp_path / "r"), "--quiet"])
    assert code == 2 and "is not a valid SSP package" in capsys.readouterr().err


def test_corrupt_fmu_inside_the_package_is_reported(ssp, tmp_path, capsys):
    import zipfile
    bad = tmp_path / "testbed.ssp"
    with zipfile.ZipFile(ssp) as src, zipfile.ZipFile(bad, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            dst.writestr(item, b"garbage" if item.filename == "resources/RateLoop.fmu" else data)
    code = main(["--fmus", str(tmp_path), "run", "small-step", "--out", str(tmp_path / "r"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "RateLoop" in err and "is not a readable FMU" in err


def test_unwritable_results_folder_is_reported(cli, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code, _, err = cli("run", "small-step", "--out", str(blocker), "--quiet")
    assert code == 2 and f"results folder {blocker} is a file" in err
    code, _, err = cli("run", "small-step", "--out", str(blocker / "sub"), "--quiet")
    assert code == 2 and "cannot create results folder" in err


def test_a_diverged_run_says_why_in_one_line_and_keeps_its_samples_marked_partial(cli, tmp_path):
    code, _, err = cli("run", "small-step", "--master", "jacobi", "--out", str(tmp_path), "--quiet")
    assert code == 2
    assert len(err.strip().splitlines()) == 1
    assert "jacobi run diverged" in err and "--set RateLoop.k_rate=" in err
    df = pd.read_csv(tmp_path / "small-step_jacobi.csv")
    meta = json.loads((tmp_path / "small-step_jacobi.json").read_text())
    assert 50 < len(df) < 600 and f"kept the {len(df)} samples up to t = {df.time.iloc[-1]:g} s" in err
    assert abs(df["Plant.antenna_rate"].iloc[-1]) > 14.0          # the sample that crossed the guard is kept
    assert (df["Plant.antenna_rate"].abs().iloc[:-1] <= 14.0).all()
    partial = meta["settings"]["partial"]
    assert partial["kind"] == "DivergenceError" and partial["time_s"] == df.time.iloc[-1]
    assert "Plant.antenna_rate" in partial["reason"] and meta["samples"] == len(df)


def test_list_shows_parameters_with_units_and_defaults(cli):
    code, out, _ = cli("list")
    assert code == 0
    assert "small-step" in out and "rate-offset-100" in out
    assert "encoder_resolution" in out and "0.0025" in out and "deg" in out


def test_the_installed_command_runs(fmus_dir, tmp_path):
    proc = subprocess.run([sys.executable, "-m", "antenna_testbed.orchestrator", "--fmus", str(fmus_dir), "run", "small-step",
                           "--stop-time", "0.05", "--out", str(tmp_path), "--quiet"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "small-step.csv").is_file()


def test_version_and_a_closed_pipe(fmus_dir):
    from antenna_testbed.components import __version__

    proc = subprocess.run([sys.executable, "-m", "antenna_testbed.orchestrator", "--version"], capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stdout.strip() == f"testbed {__version__}"
    # testbed list | head -1: the reader goes away, the command ends quietly
    proc = subprocess.run(f"'{sys.executable}' -m orchestrator --fmus '{fmus_dir}' list | head -1", shell=True,
                          capture_output=True, text=True)
    assert proc.stdout.strip() == "Scenarios:" and "Traceback" not in proc.stderr and proc.stderr == ""


def test_a_run_ends_with_its_figures_and_overrides_keep_the_default_run(cli, tmp_path):
    code, out, _ = cli("run", "large-step", "--out", str(tmp_path), "--quiet")
    assert code == 0 and "peak antenna rate (limit 1.4 deg/s)" in out and "1.4 deg/s" in out
    settling = next(line for line in out.splitlines() if "settling time, 2 % band" in line)
    assert float(settling.split()[-2]) == pytest.approx(8.85, abs=0.05)
    code, out, _ = cli("run", "large-step", "--set", "Backlash.mode=2", "--out", str(tmp_path), "--quiet")
    assert code == 0 and "large-step_Backlash.mode=2.csv" in out
    assert {p.name for p in tmp_path.glob("*.csv")} == {"large-step.csv", "large-step_Backlash.mode=2.csv"}
    code, _, err = cli("run", "large-step", "--name", "mine", "--stop-time", "0.1", "--out", str(tmp_path), "--quiet")
    assert code == 0 and (tmp_path / "mine.csv").is_file()


def test_a_run_of_another_package_with_system(cli, ssp, tmp_path):
    from antenna_testbed.orchestrator.engine.system import derive_ssp

    other = derive_ssp(ssp, tmp_path / "slow.ssp", {"PositionController": {"v_max": 0.5 * 3.141592653589793 / 180}})
    code, out, err = cli("run", "large-step", "--system", str(other), "--out", str(tmp_path), "--quiet")
    assert code == 0, err
    peak = next(line for line in out.splitlines() if "peak antenna rate" in line)
    assert float(peak.split()[-2]) == pytest.approx(0.5, abs=0.01)
    code, _, err = cli("run", "large-step", "--system", str(tmp_path / "none.ssp"), "--out", str(tmp_path))
    assert code == 2 and "none.ssp" in err


def test_plot_writes_a_png_of_the_columns_asked_for(cli, tmp_path):
    df, _ = run(cli, tmp_path, "small-step", "--stop-time", "0.5")
    code, out, _ = cli("plot", str(tmp_path / "small-step.csv"), "Plant.antenna_rate")
    assert code == 0 and (tmp_path / "small-step.png").read_bytes()[:4] == b"\x89PNG"
    code, _, err = cli("plot", str(tmp_path / "small-step.csv"))
    assert code == 2 and "already exist" in err and "--force" in err
    code, _, err = cli("plot", str(tmp_path / "small-step.csv"), "Plant.speed", "--out", str(tmp_path / "x.png"))
    assert code == 2 and "Plant.speed: not a column of" in err
    (tmp_path / "junk.csv").write_text("a,b\n1,2\n")
    code, _, err = cli("plot", str(tmp_path / "junk.csv"))
    assert code == 2 and "has no 'time' column" in err


def test_plot_never_replaces_its_input_or_a_file_that_is_not_a_png(cli, tmp_path):
    run(cli, tmp_path, "small-step", "--stop-time", "0.5")
    result = tmp_path / "small-step.csv"
    before = result.read_bytes()
    code, _, err = cli("plot", str(result), "--out", str(result), "--force")
    assert code == 2 and "a plot is a PNG file" in err
    code, _, err = cli("plot", str(result), "--out", str(tmp_path / "same.png"), "--force")
    assert code == 0
    (tmp_path / "notes.png").write_text("my notes, not a picture\n")
    code, _, err = cli("plot", str(result), "--out", str(tmp_path / "notes.png"), "--force")
    assert code == 2 and "is not a PNG; --force replaces an earlier plot only" in err
    assert (tmp_path / "notes.png").read_text() == "my notes, not a picture\n"
    other = tmp_path / "elsewhere.txt"
    other.write_text("keep me\n")
    (tmp_path / "link.png").symlink_to(other)
    code, _, err = cli("plot", str(result), "--out", str(tmp_path / "link.png"), "--force")
    assert code == 2 and "is a symbolic link" in err and other.read_text() == "keep me\n"
    assert result.read_bytes() == before


def test_build_and_validate(tmp_path, capsys):
    from antenna_testbed.components.fmu.build import MODELS
    from antenna_testbed.orchestrator.engine.system import PACKAGES, read_ssp

    assert main(["--fmus", str(tmp_path), "build"]) == 0
    out = capsys.readouterr().out
    assert sorted(p.stem for p in tmp_path.glob("*.fmu")) == sorted(MODELS)          # all six
    for name in ("testbed.ssp", "testbed-wind.ssp", "testbed-lqg.ssp"):
        assert f"built {tmp_path / name}" in out
        assert list(read_ssp(tmp_path / name).components) == list(PACKAGES[name].order)
    assert list(read_ssp(tmp_path / "testbed.ssp").components) == ["Plant", "PositionController", "RateLoop",
                                                                     "Backlash"]      # the default: its four
    assert main(["--fmus", str(tmp_path), "validate"]) == 0
    out = capsys.readouterr().out
    assert out.count("no problems") == 6 and "LQGRateLoop.fmu: no problems" in out and "Wind.fmu: no problems" in out
    (tmp_path / "Backlash.fmu").write_bytes(b"not a zip")
    assert main(["--fmus", str(tmp_path), "validate"]) == 2
    assert "Backlash.fmu is not a readable FMU" in capsys.readouterr().err


def _with_binary(src, dest, name, data):
    """A copy of the FMU ``src`` at ``dest`` whose member ``name`` is ``data`` (None: left out)."""
    import zipfile

    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            if item.filename != name:
                zout.writestr(item, zin.read(item.filename))
        if data is not None:
            zout.writestr(name, data)
    return dest


BROKEN = {
    # case: (member replaced, its new content from the real binary, what validate says)
    "garbage": ("binaries/linux64/RateLoop.so", lambda real: b"\x00garbage" * 100,
                "binaries/linux64/RateLoop.so is not an ELF file"),
    "elf header only": ("binaries/linux64/RateLoop.so", lambda real: real[:64],
                        "binaries/linux64/RateLoop.so is a truncated ELF file"),
    "missing": ("binaries/linux64/RateLoop.so", lambda real: None,
                "binaries/linux64/RateLoop.so is missing: the FMU cannot run on linux64"),
    "code zeroed": ("binaries/linux64/RateLoop.so", lambda real: b"\x00" * 64 + real[64:len(real) // 2] +
                    b"\x00" * (len(real) - len(real) // 2), "binaries/linux64/RateLoop.so is not an ELF file"),
    "crashes as it loads": ("binaries/linux64/RateLoop.so", lambda real: real[:len(real) // 4] +
                            b"\x00" * (len(real) - len(real) // 4),
                            "binaries/linux64/RateLoop.so crashed the process that loaded it (signal 11)"),
    "needs a missing library": ("binaries/linux64/RateLoop.so", lambda real: real.replace(b"libdl.so.2", b"libzz.so.2"),
                                "binaries/linux64/RateLoop.so cannot be loaded: libzz.so.2: cannot open shared object"),
    "windows garbage": ("binaries/win64/RateLoop.dll", lambda real: b"MZ" + b"\x00" * 200,
                        "binaries/win64/RateLoop.dll is not a PE file"),
    "code not found": ("resources/slavemodule.txt", lambda real: b"no_such_module_fmu",
                       "binaries/linux64/RateLoop.so loads, but fmi2Instantiate failed: FileNotFoundError"),
}


@pytest.mark.parametrize("case", BROKEN)
def test_validate_names_a_binary_that_cannot_load_and_why(fmus_dir, tmp_path, capsys, case):
    import zipfile

    from antenna_testbed.components.cores.parameters import COMPONENTS

    folder = tmp_path / "fmus"
    folder.mkdir()
    for model in COMPONENTS:
        (folder / f"{model}.fmu").write_bytes((fmus_dir / f"{model}.fmu").read_bytes())
    name, make, said = BROKEN[case]
    with zipfile.ZipFile(fmus_dir / "RateLoop.fmu") as z:
        data = make(z.read("binaries/linux64/RateLoop.so"))
    _with_binary(fmus_dir / "RateLoop.fmu", folder / "RateLoop.fmu", name, data)
    code = main(["--fmus", str(folder), "validate"])
    out = capsys.readouterr().out
    assert code == 1, out
    line = next(line for line in out.splitlines() if "RateLoop.fmu" in line)
    assert said in line, line
    assert out.count("no problems") == 3                     # the other three are fine


def test_a_lock_file_that_is_a_symbolic_link_is_refused_and_its_target_kept(cli, tmp_path):
    other = tmp_path / "precious.txt"
    other.write_text("keep me\n")
    out = tmp_path / "out"
    out.mkdir()
    (out / ".testbed.lock").symlink_to(other)
    code, _, err = cli("run", "small-step", "--out", str(out), "--quiet")
    assert code == 2 and ".testbed.lock is a symbolic link" in err, err
    assert other.read_text() == "keep me\n"
    assert sorted(p.name for p in out.iterdir()) == [".testbed.lock"]


def test_two_builds_into_one_folder_at_once_both_succeed(tmp_path):
    """Each build writes its FMUs and packages under temporary names of its own and renames them into
    place: two at once (two terminals, two CI jobs) never take each other's half-written file."""
    cmd = [sys.executable, "-m", "antenna_testbed.orchestrator", "--fmus", str(tmp_path), "build"]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    outs = [p.communicate(timeout=900) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [err[-2000:] for _, err in outs]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [f"{m}.fmu" for m in ("Backlash", "LQGRateLoop", "Plant", "PositionController", "RateLoop", "Wind")]
        + ["testbed-lqg.ssp", "testbed-wind.ssp", "testbed.ssp"])             # no .part left behind
    assert main(["--fmus", str(tmp_path), "validate"]) == 0


@pytest.mark.skipif(os.geteuid() != 0 or shutil.which("unshare") is None,
                    reason="a full temporary folder is a tmpfs mounted in a mount namespace (root, unshare)")
@pytest.mark.parametrize("room, said", [(0.3, "testbed.ssp cannot be unpacked into the temporary folder"),
                                        (1.6, ".fmu in the package cannot be unpacked into the temporary folder")])
def test_a_full_temporary_folder_is_named_with_the_fix(ssp, tmp_path, room, said):
    """The remedy for a full TMPDIR is room, not a rebuild of the FMUs."""
    folder = tmp_path / "tmpfs"
    folder.mkdir()
    size = int(ssp.stat().st_size * room) // 1024
    run = (f"mount -t tmpfs -o size={size}k tmpfs '{folder}' && TMPDIR='{folder}' '{sys.executable}' -m "
           f"antenna_testbed.orchestrator run small-step --system '{ssp}' --out '{tmp_path / 'out'}' --quiet")
    proc = subprocess.run(["unshare", "-m", "sh", "-c", run], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    assert said in proc.stderr and "No space left on device; free space there, or set TMPDIR" in proc.stderr
    assert "rebuild" not in proc.stderr


FULL_DISK = """
mount -t tmpfs -o size=2m tmpfs '{out}'
{run} --out '{out}' > /dev/null || exit 10
echo "before $(cat '{out}/small-step.csv' '{out}/small-step.json' | md5sum)"
{run} --stop-time 200 --force --out '{out}' > /dev/null
echo "rc $?"
echo "after $(cat '{out}/small-step.csv' '{out}/small-step.json' | md5sum)"
rm '{out}/small-step.csv' '{out}/small-step.json'
{run} --stop-time 200 --out '{out}' > /dev/null
echo "rc $?"
echo "left $(ls -A '{out}' | tr '\\n' ' ')"
"""


@pytest.mark.skipif(os.geteuid() != 0 or shutil.which("unshare") is None,
                    reason="a full disk is a 2 MB tmpfs mounted in a mount namespace (root, unshare)")
def test_a_full_disk_keeps_the_earlier_result_whole_and_leaves_no_partial(ssp, tmp_path):
    """A 200 s run (some 20 MB of CSV) into a 2 MB folder that holds a complete earlier result: with
    --force the earlier CSV and sidecar stay byte for byte, without it nothing is left behind; the
    one line says so and claims no samples kept."""
    out = tmp_path / "small"
    out.mkdir()
    run = f"'{sys.executable}' -m antenna_testbed.orchestrator run small-step --system '{ssp}' --quiet"
    proc = subprocess.run(["unshare", "-m", "bash", "-c", FULL_DISK.format(out=out, run=run)], capture_output=True,
                          text=True, timeout=600)
    said = dict(line.split(" ", 1) for line in proc.stdout.splitlines() if " " in line)
    assert proc.returncode == 0 and set(said) == {"before", "rc", "after", "left"}, proc.stdout + proc.stderr
    assert said["before"] == said["after"], "the earlier result changed"
    assert proc.stdout.count("rc 2") == 2
    assert said["left"].split() == [".testbed.lock"]           # no partial, no temporary file
    errors = [line for line in proc.stderr.splitlines() if line.startswith("testbed: error:")]
    assert len(errors) == 2 and all("no space left on device" in e for e in errors), proc.stderr
    assert "kept" not in proc.stderr


def test_a_results_folder_named_in_bytes_that_are_no_utf8_is_written(fmus_dir, tmp_path):
    """A folder name of Latin-1 bytes (a file system of another locale): the lock names the command
    with those bytes escaped; before, writing the lock failed with an internal error
    (UnicodeEncodeError)."""
    import os
    import subprocess
    import sys

    out = os.fsencode(str(tmp_path)) + b"/r\xe9sultats"
    proc = subprocess.run([os.fsencode(sys.executable), b"-m", b"antenna_testbed.orchestrator", b"--fmus",
                           os.fsencode(str(fmus_dir)), b"run", b"small-step", b"--stop-time", b"0.1", b"--out", out,
                           b"--quiet"], capture_output=True, timeout=300)
    assert proc.returncode == 0, proc.stderr.decode(errors="replace")
    assert os.path.isfile(out + b"/small-step.csv") and os.path.isfile(out + b"/small-step.json")


def test_list_takes_names_and_keeps_its_columns(cli):
    """testbed list NAME ...: a component, a scenario or COMPONENT.PARAM lists only those (before, any name
    was refused); an unknown name is one line naming what is allowed; every value has at most 6
    significant digits, so the unit and description columns stay aligned."""
    code, out, err = cli("list", "Plant")
    assert code == 0, err
    assert "  Plant" in out and "encoder_resolution" in out and "Scenarios:" not in out
    assert "RateLoop" not in out and "k_rate" not in out and "Jacobi-stable" not in out
    code, out, _ = cli("list", "Wind.turbulence_intensity", "wind-gusts")
    assert code == 0 and "wind-gusts" in out and "small-step " not in out and "    mean_speed" not in out
    line = next(x for x in out.splitlines() if "turbulence_intensity" in x)
    assert line.split()[1] == "0.173205"
    for argv, named in ((["Plantx"], "'Plantx'"), (["Plant.speed"], "'speed'")):
        code, out, err = cli("list", *argv)
        assert code == 2 and out == "" and len(err.strip().splitlines()) == 1 and named in err
        assert "allowed:" in err or "its parameters:" in err
    code, out, _ = cli("list")
    rows = [x for x in out.splitlines() if x.startswith("    ") and not x.startswith("     ")]
    assert len(rows) > 50
    ends = set()
    for x in rows:
        name, value = x.split()[:2]
        digits = value.lower().split("e")[0].replace("-", "").replace(".", "").lstrip("0")
        assert value in ("True", "False") or len(digits) <= 6, x
        ends.add(x.index(value, 4 + len(name)) + len(value))
    assert len(ends) == 1, "the values end in different columns"
    assert "0.17320508075688773" not in out


def test_plot_refuses_a_sidecar_in_one_line(cli, tmp_path):
    """The JSON sidecar given to testbed plot: one line naming it, what it is and what is allowed (before:
    pandas' ParserError, its message running over two lines)."""
    run(cli, tmp_path, "small-step", "--stop-time", "0.1")
    side = tmp_path / "small-step.json"
    code, out, err = cli("plot", str(side))
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1
    assert str(side) in err and "sidecar" in err and "CSV or Parquet" in err and "testbed run" in err
    assert "ParserError" not in err and str(tmp_path / "small-step.csv") in err
    assert not list(tmp_path.glob("*.png"))


def test_plot_names_the_quantity_and_the_run(cli, tmp_path):
    """The axes name the column (or the quantity several share) with its unit, the legend the columns'
    descriptions, the title the scenario and the run's settings from the sidecar; without a sidecar, the
    file name and the columns (before: the file name as the title and only 'deg' on the axis)."""
    import matplotlib.pyplot as plt

    from antenna_testbed.orchestrator.frontends import plot

    run(cli, tmp_path, "small-step", "--stop-time", "0.1", "--set", "Plant.encoder_resolution=0")
    result = tmp_path / "small-step_Plant.encoder_resolution=0.csv"
    fig = plot.figure(result, ["PositionController.position_command", "Plant.antenna_position",
                               "Plant.antenna_rate"])
    try:
        position, rate = fig.axes
        assert position.get_ylabel() == "position (deg)" and rate.get_ylabel() == "Plant.antenna_rate (deg/s)"
        legend = [t.get_text() for t in position.get_legend().get_texts()]
        assert "Plant.antenna_position: True antenna azimuth position" in legend
        title = position.get_title().replace("\n", " ")
        assert title.startswith("small-step: 0.02 deg position step")
        for part in ("testbed.ssp", "gauss-seidel master", "step 5 ms", "0.1 s", "Plant.encoder_resolution=0 deg"):
            assert part in title, title
    finally:
        plt.close(fig)
    bare = tmp_path / "bare" / "copy.csv"
    bare.parent.mkdir()
    bare.write_bytes(result.read_bytes())
    fig = plot.figure(bare, ["Plant.antenna_position"])
    try:
        assert fig.axes[0].get_title() == "copy.csv" and fig.axes[0].get_ylabel() == "Plant.antenna_position"
    finally:
        plt.close(fig)
