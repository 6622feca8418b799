"""The FMUs' Windows binary (binaries/win64/<model>.dll), checked on this Linux machine.

components/fmu/build.py cross-builds components/fmu/native/fmu_binary.c for Windows x86-64, but the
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

* Where it looks for a Python, shown with fake ones (tests/fmus/fake_python.c, a DLL with the
  C API the binary binds and the version it is built to say): put in a folder of the PATH, in
  the folder a PEP 514 registry key names, or named by TESTBED_PYTHON, a fake must be found
  there, loaded and refused for what it is (too old, not a CPython, no standard library
  beside it) without being started. No real Windows CPython can be had here; the fakes are
  what proves that the search walks those places and checks what it loads.

The Wine prefix is made once (wineboot, a few seconds to minutes) and kept in
/var/tmp/antenna-testbed-fmi for later sessions; the pytest-xdist workers take a file lock
so that one of them makes it while the others wait.
"""

import os
import re
import shutil
import struct
import subprocess
import time
import urllib.parse
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from pathlib import Path

import pytest

from antenna_testbed.components.fmu.build import DEFAULT_MODELS, MODELS, TARGETS, zig
from tests.fmus.machines import CACHE, locked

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


def run_wine(command, prefix, timeout, cwd=None, extra_env=None):
    """Run ``command`` with Wine's environment and the variables ``extra_env`` (a dict) besides;
    the CompletedProcess, its output as bytes."""
    env = {**wine_environment(prefix), **(extra_env or {})}
    return subprocess.run(command, env=env, capture_output=True, timeout=timeout, cwd=cwd)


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


@dataclass(frozen=True)
class HostRun:
    """One run of win_host.exe under Wine."""

    returncode: int
    lines: list
    """Its standard output, line by line."""
    stderr: str
    report: str
    """Its exit status, time and output, for an assertion's message."""


def unzip_fmu(fmus_dir, name, folder):
    """Unzip the FMU ``name`` into ``folder``; its GUID."""
    with zipfile.ZipFile(fmus_dir / f"{name}.fmu") as z:
        z.extractall(folder)
    return ET.parse(folder / "modelDescription.xml").getroot().get("guid")


def run_win_host(win_host, folder, name, guid, prefix, cwd, extra_env=None):
    """Run win_host.exe on the FMU ``name`` unzipped in ``folder``: its DLL loaded by its Windows path,
    the resources handed over as an encoded file: URI. ``extra_env``: variables for the Windows process."""
    dll = folder / "binaries" / "win64" / f"{name}.dll"
    command = [WINE64, str(win_host), windows_path(dll), windows_file_uri(folder / "resources"), guid]
    started = time.monotonic()
    proc = run_wine(command, prefix, HOST_TIMEOUT, cwd=cwd, extra_env=extra_env)
    took = time.monotonic() - started
    stdout = proc.stdout.decode("utf-8", errors="replace")
    stderr = proc.stderr.decode("utf-8", errors="replace")
    report = (f"win_host exited with {proc.returncode} after {took:.1f} s\n--- stdout:\n{stdout}\n"
              f"--- stderr:\n{stderr[-3000:]}")
    return HostRun(proc.returncode, stdout.splitlines(), stderr, report)


@needs_wine
@pytest.mark.parametrize("name", DEFAULT_MODELS)
def test_the_win64_binary_under_wine_explains_that_it_found_no_python(fmus_dir, wine_prefix, win_host, name,
                                                                      tmp_path):
    """The DLL of each FMU of the paper's system loads in a Windows process, has the FMI 2.0 functions,
    decodes a resource URI of an awkward folder, and, with no Windows Python around, refuses to
    instantiate with a message that lists the PATH, the registry and the loader's search path."""
    folder = tmp_path / ODD_FOLDER
    guid = unzip_fmu(fmus_dir, name, folder)
    run = run_win_host(win_host, folder, name, guid, wine_prefix, cwd=tmp_path)
    assert run.returncode == 0, run.report
    failed = expectations(run.lines, build_record(folder / "resources"))
    assert not failed, "not shown: " + "; ".join(failed) + "\n" + run.report


# ---------------------------------------------------------------------------------------------
# Where the DLL looks for a Python, shown with fake ones
# ---------------------------------------------------------------------------------------------
#
# No Windows CPython can be had here, so tests/fmus/fake_python.c stands in for one: a DLL with
# every function of the C API that the binary binds, whose Py_GetVersion says what it was
# compiled to say, and whose other functions each write "fake python: NAME called" to the
# standard error. Put where the binary should look, under the name python311.dll, an old one
# ("3.8.18 (fake)") must be found, loaded, bound, read and refused as older than 3.9; the
# refusal, naming where it was found, is the proof that the binary looked there and checked
# what it loaded, and the fake's silence that it never started it. The Plant's FMU stands for
# them all: the search is the same code in every one.

FAKE_DLL = "python311.dll"
"""The name the fakes are given: that of a CPython 3.11, which the binary looks for in every place."""
FAKE_MINOR = 11
OLD_VERSION = "3.8.18 (fake)"
"""What the old fake's Py_GetVersion returns: a real Python's version number, too old, then a mark."""
NEW_VERSION = "3.11.9 (fake)"
"""What the new fake's Py_GetVersion returns: new enough, so the binary goes on to its standard library."""
TOO_OLD = ", older than 3.9"
"""How the binary's message about one library ends when the library's Python is older than 3.9."""
FAKE_MODEL = "Plant"


@pytest.fixture(scope="module")
def fake_python(tmp_path_factory):
    """A function that builds tests/fmus/fake_python.c, a fake python311.dll, and gives its path:
    ``fake_python(version, incomplete=False)``, Py_GetVersion returning ``version``, and with
    ``incomplete`` without Py_IsInitialized. Each kind is built once (a second or so: -O2 like
    the FMUs' binaries, so that zig reuses the MinGW runtime it built for them)."""
    built = {}
    target = TARGETS["win64"][0]

    def build(version, incomplete=False):
        if (version, incomplete) not in built:
            assert '"' not in version and "\\" not in version, "the version is put in a C string as it is"
            folder = tmp_path_factory.mktemp("fake_python")
            dll = folder / FAKE_DLL
            proc = subprocess.run(
                [*zig(), "cc", "-target", target, "-shared", "-O2", "-s", f'-DFAKE_VERSION="{version}"',
                 *(["-DFAKE_INCOMPLETE"] if incomplete else []), "-o", str(dll), str(HERE / "fake_python.c")],
                capture_output=True, text=True, timeout=COMPILE_TIMEOUT, cwd=folder)
            assert proc.returncode == 0 and dll.is_file(), proc.stderr[-3000:]
            built[version, incomplete] = dll
        return built[version, incomplete]

    return build


def place(dll, folder):
    """Copy the fake ``dll`` into ``folder`` (made if needed), under its name; the copy's path."""
    folder.mkdir(parents=True, exist_ok=True)
    return Path(shutil.copy2(dll, folder / dll.name))


@pytest.fixture
def own_wine_prefix(wine_prefix, tmp_path):
    """A copy of the cached Wine prefix that this test alone uses, and may change (its registry),
    removed afterwards.

    The cached prefix must stay as wineboot made it: the tests that expect no Python anywhere
    run in it, perhaps at the same time in another pytest-xdist worker, and a registry key
    added there, even for a moment, would be seen by them. A copy has its own wineserver (a
    wineserver serves one prefix) and so its own registry; `cp -a` keeps the links of
    dosdevices (c: to drive_c, z: to /) and takes about a second.
    """
    prefix = tmp_path / "wineprefix"
    copy = subprocess.run(["cp", "-a", str(wine_prefix), str(prefix)], capture_output=True, text=True,
                          timeout=PREFIX_TIMEOUT)
    assert copy.returncode == 0, f"cannot copy the Wine prefix {wine_prefix}: {copy.stderr}"
    server_folders = wineserver_folders(prefix)
    try:
        yield prefix
    finally:
        run_wine([WINESERVER, "-k"], prefix, PREFIX_TIMEOUT)   # this copy's wineserver, started by this test
        shutil.rmtree(prefix, ignore_errors=True)
        for folder in server_folders:
            remove_spent_server_folder(folder)


def wineserver_folders(prefix):
    """The folders where the wineserver of ``prefix`` may keep its socket and lock file: one named
    server-<device>-<inode> of the prefix, under /tmp/.wine-<uid> (Wine's own choice) or, in
    Debian's Wine, under the folder of /tmp that the prefix's file "wineserver" names. Each copy
    of a prefix, a folder of its own, gets one; Wine leaves it behind with its lock file in it."""
    info = os.stat(prefix)
    name = f"server-{info.st_dev:x}-{info.st_ino:x}"
    places = [Path(f"/tmp/.wine-{os.getuid()}")]
    named = prefix / "wineserver"
    if named.is_file() and re.fullmatch(r"wine-\w+", named.read_text().strip()):
        places.append(Path("/tmp") / named.read_text().strip())
    return [place / name for place in places]


def remove_spent_server_folder(folder):
    """Remove the folder of a wineserver that has ended, if it holds nothing but its lock file."""
    try:
        if {entry.name for entry in folder.iterdir()} <= {"lock"}:
            (folder / "lock").unlink(missing_ok=True)
            folder.rmdir()
    except OSError:
        pass   # not there, or not spent: nothing to tidy


def tried(run):
    """The places that the one fmi2Error message of ``run`` says the binary tried, in its order:
    "Tried: A; B; C. Install Python ..." gives [A, B, C]. Asserts first that the host ran to its
    end, the DLL loaded and fmi2Instantiate returned NULL."""
    for line in ("loaded", "missing: none", "instance: NULL"):
        assert line in run.lines, f"win_host did not print {line!r}\n{run.report}"
    assert run.returncode == 0 and run.lines[-1:] == ["end"], run.report
    errors = [line for line in run.lines if line.startswith("log fmi2Error ")]
    assert len(errors) == 1, f"not one message at fmi2Error but {len(errors)}\n{run.report}"
    places = re.search(r"needs a CPython 3\.9 or newer.*? Tried: (.*)\. Install Python 3\.9", errors[0])
    assert places is not None, f"the message does not say that it found no Python, and where it looked\n{run.report}"
    return places.group(1).split("; ")


def fake_calls(run):
    """The functions of a fake Python that the binary called in ``run`` (Py_GetVersion is not told)."""
    return re.findall(r"^fake python: (\w+) called\r?$", run.stderr, re.MULTILINE)


def refused_as_old(entry, how, dll):
    """Whether ``entry``, one place of tried(), says that the library ``dll`` (a Windows path),
    reached as ``how`` ("a folder of the PATH,", ...), is the old fake and was refused for it.

    The binary shows the start of Py_GetVersion's text (its first 12 characters: "3.8.18 (fake"
    of "3.8.18 (fake)"), so the version is taken as shown if it starts with the number and is
    the start of the fake's.
    """
    head = f"{how} {dll}: Python "
    if not (entry.startswith(head) and entry.endswith(TOO_OLD)):
        return False
    shown = entry[len(head):-len(TOO_OLD)]
    return shown.startswith(OLD_VERSION.split()[0]) and OLD_VERSION.startswith(shown)


def run_plant(fmus_dir, win_host, prefix, tmp_path, extra_env=None):
    """The Plant's FMU unzipped in an awkward folder and run by win_host under Wine, with the
    environment variables ``extra_env`` besides Wine's own (wine_environment: no TESTBED_PYTHON,
    no PYTHONHOME unless given here). The folder of win_host.exe and the current folder, which
    the loader searches too, hold no python3N.dll."""
    folder = tmp_path / ODD_FOLDER
    guid = unzip_fmu(fmus_dir, FAKE_MODEL, folder)
    return run_win_host(win_host, folder, FAKE_MODEL, guid, prefix, cwd=tmp_path, extra_env=extra_env)


@needs_wine
def test_the_win64_binary_looks_in_each_folder_of_the_path(fmus_dir, wine_prefix, win_host, fake_python, tmp_path):
    """An old fake python311.dll in a folder that is on the Windows PATH, and only there, is found
    there, loaded, bound and refused as older than 3.9, never started.

    The folder is named like a Python installation's, with spaces and parentheses, and is
    given on the PATH with a trailing backslash, as the python.org installer writes it. Wine
    adds WINEPATH to the PATH of the Windows process; nothing else is changed, so the cached
    prefix is used as it is. TESTBED_PYTHON is not set (wine_environment), else the PATH would
    not be searched at all.
    """
    dll = place(fake_python(OLD_VERSION), tmp_path / "Programs" / "Python 3.11 (fake)")
    run = run_plant(fmus_dir, win_host, wine_prefix, tmp_path,
                    {"WINEPATH": windows_path(dll.parent) + "\\"})
    places = tried(run)
    assert any(refused_as_old(entry, "a folder of the PATH,", windows_path(dll)) for entry in places), (
        f"no place says that the PATH's {windows_path(dll)} is Python {OLD_VERSION}{TOO_OLD}: {places}"
        f"\n{run.report}")
    assert not any(entry.startswith("the PATH: no folder") for entry in places), places
    assert fake_calls(run) == [], f"the binary went on with a Python it had refused\n{run.report}"


@needs_wine
@pytest.mark.parametrize("root, short_root, install_path_end", [
    ("HKEY_CURRENT_USER", "HKCU", "\\"),
    ("HKEY_LOCAL_MACHINE", "HKLM", ""),
], ids=["HKCU, folder ending in a backslash", "HKLM, folder without one"])
def test_the_win64_binary_looks_in_the_pep514_registry_keys(fmus_dir, own_wine_prefix, win_host, fake_python,
                                                            tmp_path, root, short_root, install_path_end):
    """An old fake python311.dll in the folder that a PEP 514 InstallPath key names, and on no
    PATH, is found through the key, loaded, bound and refused as older than 3.9, never started.

    Software\\Python\\PythonCore\\3.11\\InstallPath is written as the python.org installer writes
    it: its default value the installation's folder, in HKEY_CURRENT_USER (an installation for
    one user, with the trailing backslash the installer writes) or HKEY_LOCAL_MACHINE (for all
    users, here without one: the binary must join the file name with one backslash either way).
    The key goes in a copy of the prefix (own_wine_prefix), which is thrown away afterwards.
    """
    dll = place(fake_python(OLD_VERSION), tmp_path / "Programs" / "Python 3.11 (fake)")
    key = f"{short_root}\\Software\\Python\\PythonCore\\3.{FAKE_MINOR}\\InstallPath"
    added = run_wine([WINE64, "reg", "add", key, "/ve", "/d", windows_path(dll.parent) + install_path_end, "/f"],
                     own_wine_prefix, HOST_TIMEOUT)
    assert added.returncode == 0, (
        f"wine reg add {key} failed:\n{(added.stdout + added.stderr).decode(errors='replace')}")
    run = run_plant(fmus_dir, win_host, own_wine_prefix, tmp_path)
    places = tried(run)
    how = f"the registry ({root}\\Software\\Python\\PythonCore\\3.{FAKE_MINOR}),"
    assert any(refused_as_old(entry, how, windows_path(dll)) for entry in places), (
        f"no place says that {windows_path(dll)}, found by {how[:-1]}, is Python {OLD_VERSION}{TOO_OLD}: "
        f"{places}\n{run.report}")
    assert sum(windows_path(dll) in entry for entry in places) == 1, (
        f"the fake was found somewhere else too (it is on no PATH): {places}")
    assert not any(entry.startswith("the registry: no ") for entry in places), places
    assert fake_calls(run) == [], f"the binary went on with a Python it had refused\n{run.report}"


@needs_wine
def test_the_win64_binary_tries_testbed_python_alone_even_with_pythonhome_set(fmus_dir, wine_prefix, win_host,
                                                                            fake_python, tmp_path):
    """TESTBED_PYTHON naming an old fake python311.dll (a Windows path): the fake is loaded, bound and
    refused as older than 3.9, and nothing else is tried (no python.txt, PATH, registry or loader).

    PYTHONHOME is set too, to another folder. It once replaced TESTBED_PYTHON: on Windows the
    binary reads every environment variable into one buffer, and reading PYTHONHOME (which
    the binary does as it tries a library) overwrote the value of TESTBED_PYTHON still in use.
    """
    dll = place(fake_python(OLD_VERSION), tmp_path / "Programs" / "Python 3.11 (fake)")
    home = tmp_path / "home of another Python"
    home.mkdir()
    run = run_plant(fmus_dir, win_host, wine_prefix, tmp_path,
                    {"TESTBED_PYTHON": windows_path(dll), "PYTHONHOME": windows_path(home)})
    places = tried(run)
    assert len(places) == 1, f"not TESTBED_PYTHON alone is tried: {places}\n{run.report}"
    assert refused_as_old(places[0], "TESTBED_PYTHON =", windows_path(dll)), (
        f"expected TESTBED_PYTHON = {windows_path(dll)}: Python {OLD_VERSION}{TOO_OLD}, not: {places[0]}")
    message = next(line for line in run.lines if line.startswith("log fmi2Error "))
    for elsewhere in ("the Python that built the FMU", "registry", "the loader's search path"):
        assert elsewhere not in message, f"{elsewhere!r} is tried although TESTBED_PYTHON is set: {message}"
    assert re.search(r"\bPATH\b", message) is None, f"the PATH is tried although TESTBED_PYTHON is set: {message}"
    assert fake_calls(run) == [], f"the binary went on with a Python it had refused\n{run.report}"


@needs_wine
def test_the_win64_binary_refuses_a_dll_that_is_not_a_cpython(fmus_dir, wine_prefix, win_host, fake_python,
                                                              tmp_path):
    """TESTBED_PYTHON naming a python311.dll that has all of the C API but Py_IsInitialized: the binary
    loads it, finds the function missing as it binds the API, says so and calls nothing of it.

    A DLL called python3N.dll that is no CPython (another program's, a stub) is what a search
    of the PATH meets; binding a missing function would crash the host on the first call.
    """
    dll = place(fake_python(OLD_VERSION, incomplete=True), tmp_path / "Programs" / "Not a Python")
    run = run_plant(fmus_dir, win_host, wine_prefix, tmp_path, {"TESTBED_PYTHON": windows_path(dll)})
    places = tried(run)
    assert places == [f"TESTBED_PYTHON = {windows_path(dll)}: not a CPython library (no Py_IsInitialized)"], (
        f"{places}\n{run.report}")
    assert fake_calls(run) == [], run.report


@needs_wine
def test_the_win64_binary_refuses_a_python_without_its_standard_library(fmus_dir, wine_prefix, win_host,
                                                                        fake_python, tmp_path):
    """TESTBED_PYTHON naming a new enough fake python311.dll ("3.11.9 (fake)") with nothing beside it:
    the binary asks it no more than whether it is initialized, finds no standard library
    (Lib\\os.py or python311.zip in the DLL's folder) and refuses it, never starting it.

    An interpreter started without its standard library fails at once (no encodings module)
    and ends the host's process: the check must come before Py_InitializeEx.
    """
    dll = place(fake_python(NEW_VERSION), tmp_path / "Programs" / "Python 3.11 (fake, no Lib)")
    run = run_plant(fmus_dir, win_host, wine_prefix, tmp_path, {"TESTBED_PYTHON": windows_path(dll)})
    places = tried(run)
    refusal = (f"TESTBED_PYTHON = {windows_path(dll)}: no standard library beside it "
               f"(Lib\\os.py or python3{FAKE_MINOR}.zip)")
    assert places == [refusal], f"{places}\n{run.report}"
    assert set(fake_calls(run)) <= {"Py_IsInitialized"}, f"the binary started a Python it had refused\n{run.report}"
