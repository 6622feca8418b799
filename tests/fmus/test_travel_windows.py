"""The FMUs' Windows binary (binaries/win64/<model>.dll), checked on this Linux machine.

components/build.py cross-builds components/native/fmu_binary.c for Windows x86-64, but the
suite otherwise runs only the Linux binary: a DLL that does not load, exports the wrong
names, or whose Windows-only code (#ifdef _WIN32) crashes would travel unnoticed to the first
Windows user. Two checks:

* The export table, read from the PE file here (no Windows needed): the DLL must be an
  x86-64 image whose exported names are exactly the FMI 2.0 co-simulation functions. One
  missing breaks every Windows host; one more (an internal function exported by the
  toolchain) is a defect too: it is what a host may bind to by accident.

* The DLL run under Wine by a small Windows host (tests/fmus/win_host.c): the FMU unzipped
  into a folder whose name has a space, a non-ASCII letter, '%' and '#', the resource
  location handed over as a percent-encoded file:///Z:/... URI (Wine maps the Unix root to
  drive Z:). The DLL must load, have every FMI function, say it is FMI 2.0 and, since the
  Wine prefix has no Windows Python, refuse fmi2Instantiate with an fmi2Error message that
  names every place it looked: the PATH, the PEP 514 registry keys and python3N.dll on the
  loader's search path. Those are the code paths a Windows user without Python meets first.

The Wine prefix is made once (wineboot, a few seconds to minutes) and kept in
/var/tmp/antenna-testbed-fmi for later sessions; the pytest-xdist workers take a file lock
so that one of them makes it while the others wait.
"""

import fcntl
import os
import re
import shutil
import struct
import subprocess
import time
import urllib.parse
import xml.etree.ElementTree as ET
import zipfile
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import pytest

from antenna_testbed.components.build import DEFAULT_MODELS, MODELS, TARGETS, zig

HERE = Path(__file__).parent

FMI2_CO_SIMULATION_FUNCTIONS = frozenset({
    # FMI 2.0, common functions (section 2.1)
    "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate", "fmi2FreeInstance",
    "fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate",
    "fmi2Reset", "fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString", "fmi2SetReal",
    "fmi2SetInteger", "fmi2SetBoolean", "fmi2SetString", "fmi2GetFMUstate", "fmi2SetFMUstate",
    "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate",
    "fmi2GetDirectionalDerivative",
    # FMI 2.0, co-simulation functions (section 4.2)
    "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives", "fmi2DoStep", "fmi2CancelStep",
    "fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus", "fmi2GetBooleanStatus",
    "fmi2GetStringStatus",
})
"""What an FMI 2.0 co-simulation binary exports: no more, no fewer (win_host.c checks the same list)."""

IMAGE_FILE_MACHINE_AMD64 = 0x8664
PE32_PLUS = 0x20B

# ---------------------------------------------------------------------------------------------
# The export table of a PE file
# ---------------------------------------------------------------------------------------------


class PEFormatError(ValueError):
    """The bytes are not a PE32+ image this reader understands."""


@dataclass(frozen=True)
class PEExports:
    """What the export table of a PE32+ image says."""

    machine: int
    """The COFF header's Machine (0x8664: x86-64)."""
    dll_name: str
    """The name the image gives itself in its export directory (the file it was linked as)."""
    names: tuple
    """The exported names, in the order of the export name pointer table."""
    unnamed: tuple
    """Ordinals of exported functions that have no name (exported by ordinal only)."""


def read_pe_exports(data):
    """The export table of the PE32+ image ``data`` (bytes); PEFormatError if it is not one.

    The layout (Microsoft's PE format): the DOS header's e_lfanew (at 0x3C) points to
    "PE\\0\\0", then the 20-byte COFF header (Machine, NumberOfSections, ...,
    SizeOfOptionalHeader), the optional header (Magic 0x20B for PE32+; NumberOfRvaAndSizes
    at 108, the data directories from 112, the first the export table) and the section
    table, which maps the directories' relative virtual addresses (RVAs) to file offsets.
    """

    def unpack(fmt, offset):
        if offset < 0 or offset + struct.calcsize(fmt) > len(data):
            raise PEFormatError(f"truncated: {struct.calcsize(fmt)} bytes at offset {offset} are past the end")
        return struct.unpack_from(fmt, data, offset)

    if data[:2] != b"MZ":
        raise PEFormatError(f"no DOS header (the file starts with {data[:4]!r}, not b'MZ')")
    (pe,) = unpack("<I", 0x3C)
    if data[pe:pe + 4] != b"PE\0\0":
        raise PEFormatError(f"no PE signature at e_lfanew = {pe:#x}")
    machine, sections, _, _, _, optional_size, _ = unpack("<HHIIIHH", pe + 4)
    optional = pe + 24
    (magic,) = unpack("<H", optional)
    if magic != PE32_PLUS:
        raise PEFormatError(f"the optional header's magic is {magic:#x}, not {PE32_PLUS:#x} (PE32+)")
    (directories,) = unpack("<I", optional + 108)
    export_rva, _ = unpack("<II", optional + 112) if directories > 0 else (0, 0)
    table = [unpack("<8sIIII", optional + optional_size + 40 * i) for i in range(sections)]

    def offset(rva):
        """The file offset of the relative virtual address ``rva``."""
        for _, virtual_size, address, raw_size, raw_offset in table:
            if address <= rva < address + max(virtual_size, raw_size):
                if rva - address >= raw_size:
                    raise PEFormatError(f"RVA {rva:#x} is in a section's uninitialized part")
                return raw_offset + rva - address
        raise PEFormatError(f"RVA {rva:#x} is in no section")

    def c_string(rva):
        start = offset(rva)
        end = data.find(b"\0", start)
        if end < 0:
            raise PEFormatError(f"the string at RVA {rva:#x} does not end")
        return data[start:end].decode("ascii", errors="replace")

    if export_rva == 0:
        return PEExports(machine, "", (), ())
    (_, _, _, _, name_rva, ordinal_base, functions, names, functions_rva, names_rva,
     ordinals_rva) = unpack("<IIHHIIIIIII", offset(export_rva))
    addresses = [unpack("<I", offset(functions_rva) + 4 * i)[0] for i in range(functions)] if functions else []
    named = tuple(c_string(unpack("<I", offset(names_rva) + 4 * i)[0]) for i in range(names))
    indices = {unpack("<H", offset(ordinals_rva) + 2 * i)[0] for i in range(names)}
    unnamed = tuple(ordinal_base + i for i, address in enumerate(addresses) if address and i not in indices)
    return PEExports(machine, c_string(name_rva), named, unnamed)


def fmu_binary(fmus_dir, name, platform="win64"):
    """The bytes of the FMU's binary for ``platform``, read from the .fmu."""
    suffix = TARGETS[platform][1]
    with zipfile.ZipFile(fmus_dir / f"{name}.fmu") as z:
        return z.read(f"binaries/{platform}/{name}{suffix}")


@pytest.mark.parametrize("name", sorted(MODELS))
def test_the_win64_binary_exports_exactly_the_fmi2_co_simulation_functions(fmus_dir, name):
    """The DLL is x86-64 and exports the 34 FMI 2.0 co-simulation functions by name, and nothing else."""
    pe = read_pe_exports(fmu_binary(fmus_dir, name))
    assert pe.machine == IMAGE_FILE_MACHINE_AMD64, f"machine {pe.machine:#06x}, not x86-64 (0x8664)"
    names = set(pe.names)
    assert len(names) == len(pe.names), f"a name is exported twice: {sorted(pe.names)}"
    assert names == FMI2_CO_SIMULATION_FUNCTIONS, (
        f"missing: {sorted(FMI2_CO_SIMULATION_FUNCTIONS - names)}; "
        f"exported but not FMI 2.0 co-simulation: {sorted(names - FMI2_CO_SIMULATION_FUNCTIONS)}")
    assert pe.unnamed == (), f"functions exported by ordinal only: {pe.unnamed}"


def test_the_export_reader_refuses_the_linux_binary(fmus_dir):
    """The reader tells a file that is not a PE image from one with no exports (the .so is ELF)."""
    with pytest.raises(PEFormatError, match="no DOS header"):
        read_pe_exports(fmu_binary(fmus_dir, "Plant", "linux64"))


# ---------------------------------------------------------------------------------------------
# The DLL under Wine
# ---------------------------------------------------------------------------------------------


def _wine_program(*names):
    """The first of ``names`` on the PATH or in the folders where distributions put Wine's programs."""
    for name in names:
        found = shutil.which(name)
        if found:
            return found
        for folder in ("/usr/lib/wine", "/usr/lib64/wine", "/opt/wine-stable/bin"):
            if os.access(os.path.join(folder, name), os.X_OK):
                return os.path.join(folder, name)
    return None


WINE64 = _wine_program("wine64")
WINESERVER = _wine_program("wineserver64", "wineserver")
needs_wine = pytest.mark.skipif(
    WINE64 is None or WINESERVER is None,
    reason="wine64 is not installed, so the win64 binary is checked by its export table only; "
           "to run it too: apt-get install wine64 (Debian, Ubuntu)")

CACHE = Path("/var/tmp/antenna-testbed-fmi")
"""Where the Wine prefix is kept between sessions (one per user: Wine refuses a prefix it does not own)."""
ODD_FOLDER = "a é %#"
"""A folder name that a resource URI must encode: a space, a non-ASCII letter, '%' and '#'."""

PREFIX_TIMEOUT = 1200
"""Seconds for making the prefix: wineboot takes seconds when idle, much longer on a busy machine."""
COMPILE_TIMEOUT = 1800
"""Seconds for compiling win_host.exe: zig builds its MinGW C runtime on first use (minutes)."""
HOST_TIMEOUT = 600
"""Seconds for one run of the host: a second or two normally."""


def wine_environment(prefix):
    """The whole environment handed to Wine: nothing of this process's, so no TESTBED_PYTHON (which
    would make the DLL try that alone), no PYTHONHOME, no DISPLAY (no window can open).

    The locale is UTF-8: Wine converts Unix file names with the locale's character set, and in
    the C locale the folder "a é %#" (UTF-8 on disk) would not be the one the decoded URI names.
    """
    return {
        "PATH": "/usr/bin:/bin",
        "HOME": os.environ.get("HOME") or str(prefix.parent),
        "LC_ALL": "C.UTF-8",
        "WINEPREFIX": str(prefix),
        "WINEDEBUG": "-all",
        "WINEDLLOVERRIDES": "mscoree,mshtml=",   # no offer to install Wine Mono or Gecko
    }


def run_wine(command, prefix, timeout, cwd=None):
    """Run ``command`` with Wine's environment; the CompletedProcess, its output as bytes."""
    return subprocess.run(command, env=wine_environment(prefix), capture_output=True, timeout=timeout, cwd=cwd)


@contextmanager
def locked(path):
    """Hold an exclusive lock on the file ``path`` (made if needed), across processes."""
    with open(path, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def shared_wine_prefix():
    """The cached Wine prefix, made by the first process that needs it while the others wait for it.

    A prefix is taken once its "ready" mark exists, written after wineboot ended and its
    wineserver wrote the registry; a prefix without the mark (a run killed half way) is made anew.
    """
    CACHE.mkdir(parents=True, exist_ok=True)
    prefix = CACHE / f"wineprefix-{os.getuid()}"
    ready = prefix / "ready"
    with locked(CACHE / f"{prefix.name}.lock"):
        if not ready.is_file():
            shutil.rmtree(prefix, ignore_errors=True)
            boot = run_wine([WINE64, "wineboot", "-i"], prefix, PREFIX_TIMEOUT)
            done = run_wine([WINESERVER, "-w"], prefix, PREFIX_TIMEOUT)
            assert boot.returncode == 0 and done.returncode == 0 and (prefix / "system.reg").is_file(), (
                f"wineboot could not make the prefix {prefix}:\n"
                + (boot.stdout + boot.stderr + done.stderr).decode(errors="replace")[-3000:])
            ready.write_text(subprocess.run([WINE64, "--version"], capture_output=True, text=True).stdout)
    return prefix


@pytest.fixture(scope="module")
def wine_prefix():
    return shared_wine_prefix()


@pytest.fixture(scope="module")
def win_host(tmp_path_factory):
    """tests/fmus/win_host.c, cross-compiled for Windows x86-64 by the build's zig toolchain."""
    exe = tmp_path_factory.mktemp("win_host") / "win_host.exe"
    target = TARGETS["win64"][0]
    proc = subprocess.run([*zig(), "cc", "-target", target, "-O1", "-o", str(exe), str(HERE / "win_host.c"),
                           "-lshell32"], capture_output=True, text=True, timeout=COMPILE_TIMEOUT)
    assert proc.returncode == 0 and exe.is_file(), proc.stderr[-3000:]
    return exe


def windows_path(path):
    """The Windows path of an absolute Unix path under Wine: Z: is the Unix root."""
    return "Z:" + str(path).replace("/", "\\")


def windows_file_uri(path):
    """The file: URI of an absolute Unix path as a Windows program under Wine sees it,
    percent-encoded as RFC 3986 says (UTF-8): file:///Z:/tmp/a%20%C3%A9%20%25%23/resources."""
    return "file:///Z:" + urllib.parse.quote(str(path), safe="/")


def build_record(resources):
    """The library named in resources/python.txt (the Python that built the FMU), or None."""
    lines = (resources / "python.txt").read_text(encoding="utf-8").splitlines()
    return next((line.strip() for line in lines if line.strip() and not line.startswith("#")), None)


def expectations(lines, built_by):
    """What the host's output ``lines`` must show for a DLL that finds no Python: the names of the
    expectations not met. ``built_by``: the library resources/python.txt names, or None."""
    errors = [line for line in lines if line.startswith("log fmi2Error ")]
    message = errors[0] if len(errors) == 1 else ""
    checks = {
        "the DLL loads": "loaded" in lines,
        "no FMI 2.0 function is missing": "missing: none" in lines,
        "fmi2GetVersion is 2.0": "version: 2.0" in lines,
        "fmi2GetTypesPlatform is default": "types platform: default" in lines,
        "fmi2Instantiate returns NULL": "instance: NULL" in lines,
        "the host ran to its end": lines[-1:] == ["end"],
        "exactly one message is logged at fmi2Error": len(errors) == 1,
        "it says no Python could be used": "needs a CPython 3.9 or newer" in message,
        "the resources folder, named by the encoded URI, is found": "resource location" not in message,
        "its python.txt is read (the Python that built the FMU is tried)":
            built_by is None or "the Python that built the FMU" in message and built_by in message,
        "it names the PATH": re.search(r"\bPATH\b", message) is not None,
        "it names the registry keys": "Software\\Python\\PythonCore" in message,
        "it names python3N.dll on the loader's search path, N = 13..9":
            "the loader's search path" in message and all(f"python3{n}.dll" in message for n in range(9, 14)),
    }
    return [what for what, ok in checks.items() if not ok]


@needs_wine
@pytest.mark.parametrize("name", DEFAULT_MODELS)
def test_the_win64_binary_under_wine_explains_that_it_found_no_python(fmus_dir, wine_prefix, win_host, name,
                                                                      tmp_path):
    """The DLL of each FMU of the paper's system loads in a Windows process, has the FMI 2.0 functions,
    decodes a resource URI of an awkward folder, and, with no Windows Python around, refuses to
    instantiate with a message that lists the PATH, the registry and the loader's search path."""
    folder = tmp_path / ODD_FOLDER
    with zipfile.ZipFile(fmus_dir / f"{name}.fmu") as z:
        z.extractall(folder)
    guid = ET.parse(folder / "modelDescription.xml").getroot().get("guid")
    dll = folder / "binaries" / "win64" / f"{name}.dll"
    command = [WINE64, str(win_host), windows_path(dll), windows_file_uri(folder / "resources"), guid]
    started = time.monotonic()
    proc = run_wine(command, wine_prefix, HOST_TIMEOUT, cwd=tmp_path)
    took = time.monotonic() - started
    stdout = proc.stdout.decode("utf-8", errors="replace")
    stderr = proc.stderr.decode("utf-8", errors="replace")
    report = (f"win_host exited with {proc.returncode} after {took:.1f} s\n--- stdout:\n{stdout}\n"
              f"--- stderr:\n{stderr[-3000:]}")
    assert proc.returncode == 0, report
    failed = expectations(stdout.splitlines(), build_record(folder / "resources"))
    assert not failed, "not shown: " + "; ".join(failed) + "\n" + report
