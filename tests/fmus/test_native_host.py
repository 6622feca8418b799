"""The FMUs in a native host with no Python of its own (tests/fmus/native_host.c), as packaged.

What OMSimulator, fmusim and the Compliance Checker do, checked by hand (docs/INTEROP.md),
here with a host compiled from a page of C so that the suite sees it too.
"""

import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest

from antenna_testbed.components.fmu.build import MODELS, zig

HERE = Path(__file__).parent


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    exe = tmp_path_factory.mktemp("native_host") / "native_host"
    subprocess.run([*zig(), "cc", "-O1", "-o", str(exe), str(HERE / "native_host.c"), "-ldl"], check=True)
    return exe


def unpack(fmus_dir, name, dest):
    """(binary, resources URI, GUID, value reference of the first output) of the FMU unpacked into dest."""
    with zipfile.ZipFile(fmus_dir / f"{name}.fmu") as z:
        z.extractall(dest)
    md = ET.parse(dest / "modelDescription.xml").getroot()
    vr = next(v.get("valueReference") for v in md.iter("ScalarVariable") if v.get("causality") == "output")
    return dest / "binaries" / "linux64" / f"{name}.so", (dest / "resources").as_uri(), md.get("guid"), vr


def decoy_python(folder):
    """A folder whose bin/python3 is first on a PATH and whose lib/python3.X is not a standard library:
    what an embedded interpreter finds on a machine with a second installation (the system's
    python3 beside a pyenv, conda or venv build)."""
    (folder / "bin").mkdir(parents=True)
    (folder / "bin" / "python3").write_text("#!/bin/sh\nexit 1\n")
    (folder / "bin" / "python3").chmod(0o755)
    lib = folder / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}"
    lib.mkdir(parents=True)
    (lib / "os.py").write_text("raise ImportError('not a standard library')\n")
    return folder / "bin"


@pytest.mark.parametrize("name", sorted(MODELS))
def test_each_fmu_runs_in_a_native_host_whose_path_finds_another_python_first(fmus_dir, host, name, tmp_path):
    binary, uri, guid, vr = unpack(fmus_dir, name, tmp_path / name)
    env = {"PATH": f"{decoy_python(tmp_path / 'decoy')}:/usr/bin:/bin"}       # nothing else: no PYTHONHOME
    proc = subprocess.run([str(host), str(binary), uri, guid, "3", "200", vr], capture_output=True, text=True,
                          env=env, timeout=120)
    assert proc.returncode == 0, proc.stdout[-1500:] + proc.stderr[-1500:]
    assert "log " not in proc.stdout, proc.stdout            # no warning or error logged
    value = float(proc.stdout.split("value ")[-1])
    assert value == value and abs(value) < 1e6


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed")
def test_a_native_host_ends_without_touching_freed_memory(fmus_dir, host, tmp_path):
    """pythonfmu's binary, which the FMUs carried before their own made every call, released its
    Python state twice at exit (a C++ static, then an ELF destructor): heap corruption that
    aborted one process in some hundreds. Valgrind sees every such access, deterministically."""
    binary, uri, guid, vr = unpack(fmus_dir, "Plant", tmp_path / "Plant")
    proc = subprocess.run(["valgrind", "-q", "--error-exitcode=99", str(host), str(binary), uri, guid, "3", "100",
                           vr], capture_output=True, text=True, env={"PATH": "/usr/bin:/bin"}, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]


def test_an_instantiation_with_another_guid_is_refused_naming_both(fmus_dir, host, tmp_path):
    """FMI 2.0, fmi2Instantiate: the GUID is "used to check that the modelDescription.xml file is
    compatible with the C code of the FMU". A host that read another build's modelDescription.xml
    gets NULL, and the message names both GUIDs."""
    binary, uri, guid, vr = unpack(fmus_dir, "RateLoop", tmp_path / "RateLoop")
    other = "{00000000-1111-2222-3333-444444444444}"
    proc = subprocess.run([str(host), str(binary), uri, other, "1", "1", vr], capture_output=True, text=True,
                          env={"PATH": "/usr/bin:/bin"}, timeout=120)
    assert proc.returncode == 1 and "fmi2Instantiate failed" in proc.stdout
    assert f"the GUID given, {other}, is not this FMU's, {guid}" in proc.stdout, proc.stdout
