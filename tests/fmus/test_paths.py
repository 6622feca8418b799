"""Any folder a host unzips into: spaces, non-ASCII letters, '%', '#', long paths.

A host hands the FMU its resources folder as a file: URI (FMI 2.0, section 2.1.7). The
binary decodes it as RFC 3986 says (percent-encoded UTF-8 bytes; file:///p,
file://localhost/p, file:/p), and takes a path that a host passed unencoded as it is, so
both kinds of host reach the same folder. Checked with fmpy (whose ``unzipdir`` is any
folder), with the native host (tests/fmus/native_host.c) on encoded and unencoded URIs, and
with a whole run whose TMPDIR, where the orchestrator unpacks the package, is such a folder.
"""

import os
import subprocess
import sys
import zipfile
from pathlib import Path
from urllib.parse import quote

import pytest

from antenna_testbed.components.fmu.build import DEFAULT_MODELS, zig

HERE = Path(__file__).parent
ODD = "a é %41 %# x"
"""A folder name with a space, a non-ASCII letter, '%' followed by two hex digits (so that a
host which does not encode its path and a decoder which decodes it would disagree), '%' alone
and '#'."""


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    exe = tmp_path_factory.mktemp("native_host") / "native_host"
    subprocess.run([*zig(), "cc", "-O1", "-o", str(exe), str(HERE / "native_host.c"), "-ldl"], check=True,
                   capture_output=True)
    return exe


def odd_folder(tmp_path, depth=1):
    folder = tmp_path
    for i in range(depth):
        folder = folder / f"{ODD} {i}"
    folder.mkdir(parents=True)
    return folder


def unpack(fmus_dir, model, folder):
    import xml.etree.ElementTree as ET

    with zipfile.ZipFile(fmus_dir / f"{model}.fmu") as z:
        z.extractall(folder)
    md = ET.parse(folder / "modelDescription.xml").getroot()
    vr = next(v.get("valueReference") for v in md.iter("ScalarVariable") if v.get("causality") == "output")
    return folder / "binaries" / "linux64" / f"{model}.so", md.get("guid"), vr


@pytest.mark.parametrize("model", DEFAULT_MODELS)
def test_fmpy_runs_each_fmu_unzipped_into_an_odd_folder(fmus_dir, model, tmp_path):
    from fmpy import extract, simulate_fmu

    plain = simulate_fmu(str(fmus_dir / f"{model}.fmu"), stop_time=0.5, output_interval=0.005)
    unzipdir = extract(str(fmus_dir / f"{model}.fmu"), unzipdir=str(odd_folder(tmp_path) / model))
    odd = simulate_fmu(unzipdir, stop_time=0.5, output_interval=0.005)
    assert ODD in str(unzipdir)
    assert odd.tolist() == plain.tolist()


# the URI of the resources folder, as hosts write it
URIS = {
    "encoded": lambda p: p.as_uri(),                              # fmpy, Python's pathlib
    "unencoded": lambda p: "file://" + str(p),                    # a host that pastes the path
    "localhost": lambda p: "file://localhost" + quote(str(p)),
    "one slash": lambda p: "file:" + quote(str(p)),
    "trailing slash": lambda p: p.as_uri() + "/",
}


@pytest.mark.parametrize("form", URIS)
def test_the_native_host_reaches_the_resources_however_the_uri_is_written(fmus_dir, host, form, tmp_path):
    binary, guid, vr = unpack(fmus_dir, "RateLoop", odd_folder(tmp_path) / "RateLoop")
    uri = URIS[form](binary.parent.parent.parent / "resources")
    proc = subprocess.run([str(host), str(binary), uri, guid, "2", "50", vr], capture_output=True, text=True,
                          env={"PATH": "/usr/bin:/bin"}, timeout=120)
    assert proc.returncode == 0, (uri, proc.stdout[-2000:], proc.stderr[-2000:])
    assert "log " not in proc.stdout


def test_a_long_path_of_odd_folders(fmus_dir, host, tmp_path):
    folder = odd_folder(tmp_path, depth=24)                       # some 350 bytes of path
    assert len(str(folder).encode()) > 300
    binary, guid, vr = unpack(fmus_dir, "Backlash", folder / "Backlash")
    proc = subprocess.run([str(host), str(binary), (folder / "Backlash" / "resources").as_uri(), guid, "1", "20", vr],
                          capture_output=True, text=True, env={"PATH": "/usr/bin:/bin"}, timeout=120)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]


def test_a_resource_location_that_is_no_folder_is_refused_naming_it(fmus_dir, host, tmp_path):
    binary, guid, vr = unpack(fmus_dir, "RateLoop", odd_folder(tmp_path) / "RateLoop")
    wrong = (tmp_path / "nowhere" / "resources").as_uri()
    proc = subprocess.run([str(host), str(binary), wrong, guid, "1", "1", vr], capture_output=True, text=True,
                          env={"PATH": "/usr/bin:/bin"}, timeout=120)
    assert proc.returncode != 0
    assert f"the resource location {wrong} is not a folder" in proc.stdout, proc.stdout


@pytest.mark.slow
def test_a_run_whose_temporary_folder_is_odd(fmus_dir, tmp_path):
    """The orchestrator unpacks the package under TMPDIR: a Windows user folder or 'My Documents'."""
    tmp = odd_folder(tmp_path / "tmp")
    out = odd_folder(tmp_path / "out")
    env = {k: v for k, v in os.environ.items() if k != "TESTBED_PYTHON"}
    env["TMPDIR"] = str(tmp)
    proc = subprocess.run([sys.executable, "-m", "antenna_testbed.orchestrator", "--fmus", str(fmus_dir), "run",
                           "small-step", "--out", str(out), "--quiet"], capture_output=True, text=True, env=env,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (out / "small-step.csv").stat().st_size > 100_000
    assert "settling time" in proc.stdout

