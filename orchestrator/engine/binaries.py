"""The binaries an FMU carries, checked as a receiving tool would meet them (``testbed validate``).

Every FMU of this project carries ``binaries/linux64/<model>.so`` and
``binaries/win64/<model>.dll`` (components.fmu.build.TARGETS). For each, ``binary_problems``
says whether it is there and is a shared library of its platform (ELF64 x86-64, PE32+
x86-64); the one for the platform this runs on is then loaded in a child process, which
instantiates the FMU with its GUID and frees it, so that a binary that cannot load, or
crashes as it loads, is named with the reason and never takes the caller down.
"""

import json
import platform
import struct
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from antenna_testbed.components.fmu.build import TARGETS

CHILD = r'''
import ctypes, json, sys
from pathlib import Path
binary, resources, guid = sys.argv[1:4]
messages = []
LOGGER = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p)
class Callbacks(ctypes.Structure):
    _fields_ = [("logger", LOGGER), ("allocateMemory", ctypes.c_void_p), ("freeMemory", ctypes.c_void_p),
                ("stepFinished", ctypes.c_void_p), ("componentEnvironment", ctypes.c_void_p)]
try:
    lib = ctypes.CDLL(binary)
except OSError as err:
    print(json.dumps({"loaded": False, "error": str(err)}))
    sys.exit(0)
lib.fmi2Instantiate.restype = ctypes.c_void_p
lib.fmi2Instantiate.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p,
                                ctypes.POINTER(Callbacks), ctypes.c_int, ctypes.c_int]
lib.fmi2FreeInstance.argtypes = [ctypes.c_void_p]
cb = Callbacks(LOGGER(lambda env, name, status, cat, msg: messages.append((status, msg.decode(errors="replace")))),
               None, None, None, None)
c = lib.fmi2Instantiate(b"validate", 1, guid.encode(), Path(resources).as_uri().encode(), ctypes.byref(cb), 0, 0)
if c:
    lib.fmi2FreeInstance(ctypes.c_void_p(c))
print(json.dumps({"loaded": True, "instantiated": bool(c), "messages": messages}))
'''
"""The child that loads a binary: it prints one JSON line."""


def this_platform():
    """The FMI platform folder of this machine (linux64, win64), or None for one no FMU here carries."""
    machine = platform.machine().lower()
    if machine not in ("x86_64", "amd64"):
        return None
    return {"linux": "linux64", "win32": "win64"}.get(sys.platform)


def _format_problem(data, platform_name):
    """Why ``data`` is not a shared library for ``platform_name``, or None."""
    if platform_name == "linux64":
        if len(data) < 64 or data[:4] != b"\x7fELF":
            return "not an ELF file"
        if data[4] != 2 or data[5] != 1:
            return "not a 64-bit little-endian ELF file"
        e_type, e_machine = struct.unpack_from("<HH", data, 16)
        if e_machine != 62:
            return f"an ELF file for machine {e_machine}, not x86-64 (62)"
        if e_type != 3:
            return f"an ELF file of type {e_type}, not a shared library (3)"
        shoff, = struct.unpack_from("<Q", data, 40)
        shentsize, shnum = struct.unpack_from("<HH", data, 58)
        if shoff + shentsize * shnum > len(data):
            return f"a truncated ELF file ({len(data)} bytes; its section headers end at byte {shoff + shentsize * shnum})"
        return None
    if platform_name == "win64":
        if len(data) < 64 or data[:2] != b"MZ":
            return "not a PE file (no MZ header)"
        pe, = struct.unpack_from("<I", data, 0x3C)
        if pe + 24 > len(data) or data[pe:pe + 4] != b"PE\0\0":
            return "not a PE file (no PE signature)"
        machine, = struct.unpack_from("<H", data, pe + 4)
        characteristics, = struct.unpack_from("<H", data, pe + 22)
        if machine != 0x8664:
            return f"a PE file for machine {machine:#x}, not x86-64 (0x8664)"
        if not characteristics & 0x2000:
            return "a PE file that is not a DLL"
        return None
    return None


def binary_problems(fmu, load=True, timeout=120):
    """The problems of the binaries of ``fmu`` (a path): a list of one-line messages, empty if none.

    ``load``: also load the binary of this platform in a child process and instantiate the FMU."""
    fmu = Path(fmu)
    problems = []
    with zipfile.ZipFile(fmu) as z:
        names = set(z.namelist())
        md = ET.fromstring(z.read("modelDescription.xml"))
        cs = md.find("CoSimulation")
        model = cs.get("modelIdentifier") if cs is not None else None
        if not model:
            return ["modelDescription.xml names no co-simulation modelIdentifier"]
        for platform_name, (_, suffix, _) in TARGETS.items():
            name = f"binaries/{platform_name}/{model}{suffix}"
            if name not in names:
                problems.append(f"{name} is missing: the FMU cannot run on {platform_name}")
                continue
            why = _format_problem(z.read(name), platform_name)
            if why:
                problems.append(f"{name} is {why}")
        here = this_platform()
        if not load or here is None or any(f"binaries/{here}/" in p for p in problems):
            return problems
        with tempfile.TemporaryDirectory(prefix="testbed_validate_") as tmp:
            z.extractall(tmp)
            binary = Path(tmp) / "binaries" / here / f"{model}{TARGETS[here][1]}"
            problems += _load_problems(binary, Path(tmp) / "resources", md.get("guid"), here, timeout)
    return problems


def _load_problems(binary, resources, guid, here, timeout):
    name = f"binaries/{here}/{binary.name}"
    try:
        proc = subprocess.run([sys.executable, "-I", "-c", CHILD, str(binary), str(resources), guid or ""],
                              capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return [f"{name} did not load and instantiate within {timeout} s"]
    if proc.returncode != 0:
        signal = f"signal {-proc.returncode}" if proc.returncode < 0 else f"status {proc.returncode}"
        tail = proc.stderr.strip().splitlines()[-1:] or [""]
        return [f"{name} crashed the process that loaded it ({signal}) {tail[0]}".rstrip()]
    try:
        out = json.loads(proc.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        return [f"{name}: the process that loaded it said nothing readable: {proc.stdout[-300:]!r}"]
    if not out["loaded"]:
        return [f"{name} cannot be loaded: {out['error']}"]
    said = "; ".join(m for s, m in out["messages"] if s >= 2)
    if not out["instantiated"]:
        return [f"{name} loads, but fmi2Instantiate failed: {said or 'no reason given'}"]
    if said:
        return [f"{name}: fmi2Instantiate said: {said}"]
    return []
