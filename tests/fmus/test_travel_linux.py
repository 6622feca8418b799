"""The FMUs' Linux binary travels: it needs nothing newer than glibc 2.17 and runs the same
bits on any CPython 3.9 or newer it finds on the machine it is taken to.

components/fmu/build.py cross-builds components/fmu/native/fmu_binary.c for glibc 2.17 so that one
binary serves old and new Linux systems, and the binary looks for a Python in the order its
header comment gives (TESTBED_PYTHON, the build's libpython named in resources/python.txt,
each python3 on the PATH with the libpython beside it, the loader's search path). These
tests check both promises from outside, with a native host of their own
(tests/fmus/fmi_host.c, also built for glibc 2.17) that has no Python:

- the ELF symbol versions every linux64 binary needs (no glibc newer than 2.17, no C++
  runtime, only the C library's own shared objects);
- a Debian 11 root (glibc 2.31, Python 3.9 only, not the build's Python): the four FMUs of
  the default system give the same outputs, bit for bit, as on the build machine;
- a mount namespace that hides the build's Python and the distribution's libpython: each
  of pyenv's Pythons 3.9 to 3.13 but the build's, offered on the PATH alone, gives the same bits,
  and a TESTBED_PYTHON that names nothing makes fmi2Instantiate fail with a message that
  says so.
"""

import glob
import os
import re
import shlex
import shutil
import struct
import subprocess
import sys
import tempfile
import urllib.error
import urllib.request
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from pathlib import Path

import pytest

from antenna_testbed.components.fmu.build import DEFAULT_MODELS, zig
from tests.fmus.machines import CACHE, locked

HERE = Path(__file__).parent
HOST_SOURCE = HERE / "fmi_host.c"
HOST_TARGET = "x86_64-linux-gnu.2.17"
"""The same target as the FMUs' Linux binary (components.fmu.build.TARGETS["linux64"])."""

STEPS = 400
"""Steps of 5 ms (2 s) in every comparison run: long enough for the Plant's backlash to
close and the PositionController's filters and integrator to move."""

INPUTS = {
    # model: {input name: constant value (SI)}; every input of the model gets a nonzero value
    "Plant": {"torque_command_1": 0.02, "torque_command_2": 0.01, "disturbance_torque": -0.5},
    "RateLoop": {"rate_command": 0.01, "rate_feedback": 0.002},
    "PositionController": {"position_command": 0.02, "encoder_position": 0.001},
    "Backlash": {"torque_command": 0.3},
}
DYNAMIC = ("Plant", "PositionController")
"""The models whose outputs must change under constant inputs: the Plant integrates its
torques and the PositionController its error and command filters. The RateLoop (a
proportional controller) and the Backlash (a split of the torque command) are direct
feedthroughs of their inputs, so theirs stay constant while the inputs do."""

GLIBC_NEWEST = (2, 17)
ALLOWED_LIBRARIES = ("libc.so.6", "libdl.so.2", "libpthread.so.0", "libm.so.6", "ld-linux-x86-64.so.2")

DEBIAN_MIRROR = "http://deb.debian.org/debian"
DEBIAN_SUITE = "bullseye"
DEBIAN_PACKAGES = ("libpython3.9",)
"""What the root needs beyond minbase: libpython3.9 (the shared library, in
/usr/lib/x86_64-linux-gnu) depends on libpython3.9-stdlib, which depends on
libpython3.9-minimal (/usr/lib/python3.9/os.py and the rest of the core standard library);
debootstrap installs what --include names with its dependencies. No python3 executable is
installed: the binary must find the library on the loader's search path."""
DEBIAN_LIBPYTHON = "/usr/lib/x86_64-linux-gnu/libpython3.9.so.1.0"
DEBIAN_STDLIB = "/usr/lib/python3.9/os.py"
ROOT_CACHE = CACHE
DEBIAN_ROOT = ROOT_CACHE / DEBIAN_SUITE
"""The Debian 11 root, built once and kept across test runs (a few minutes to build, about
250 MB); delete the folder to have it built again."""

PYENV_VERSIONS = Path(os.environ.get("PYENV_ROOT") or Path.home() / ".pyenv") / "versions"
OFFERED_MINORS = tuple(m for m in (9, 10, 11, 12, 13) if m != sys.version_info.minor)
"""The Pythons offered one at a time in the mount namespace: pyenv's 3.9 to 3.13 but the build's
(the Python running the tests, which the namespace hides)."""
UNSHARE = shutil.which("unshare") or next((p for p in ("/usr/bin/unshare", "/bin/unshare") if os.access(p, os.X_OK)),
                                          None)
RUN_TIMEOUT = 600
"""Seconds one run of the host may take; it takes well under one, but a busy machine is slow."""


# ---------------------------------------------------------------------------- a small ELF reader

SHT_DYNAMIC = 6
SHT_GNU_VERNEED = 0x6FFFFFFE
DT_NEEDED = 1
EM_X86_64 = 62


@dataclass
class ElfNeeds:
    """What an ELF file asks of the dynamic loader: the libraries of its DT_NEEDED entries and,
    from its version-needs section (.gnu.version_r), the symbol versions it needs of each library."""

    machine: int
    needed: list
    versions: dict        # {library: [version name, ...]}


def _c_string(data, offset):
    end = data.index(b"\0", offset)
    return data[offset:end].decode("ascii", "replace")


def read_elf_needs(path):
    """The ``ElfNeeds`` of the ELF64 little-endian file at ``path``, read with struct alone.

    It walks the section headers for the dynamic section (DT_NEEDED: string offsets into the
    section's linked string table) and the GNU version-needs section: a chain of Verneed
    records (vn_version, vn_cnt, vn_file, vn_aux, vn_next), each naming a library (vn_file)
    and leading to a chain of Vernaux records (vna_hash, vna_flags, vna_other, vna_name,
    vna_next), each naming one version (vna_name) needed of it. ValueError if the file is not
    an ELF64 little-endian file.
    """
    data = Path(path).read_bytes()
    if data[:4] != b"\x7fELF" or data[4] != 2 or data[5] != 1:
        raise ValueError(f"{path} is not an ELF64 little-endian file")
    header = struct.unpack_from("<16sHHIQQQIHHHHHH", data, 0)      # Elf64_Ehdr
    machine, shoff, shentsize, shnum = header[2], header[6], header[11], header[12]
    sections = [struct.unpack_from("<IIQQQQIIQQ", data, shoff + i * shentsize) for i in range(shnum)]
    needed, versions = [], {}
    for _, sh_type, _, _, offset, size, link, info, _, entsize in sections:
        strings = sections[link][4] if link < len(sections) else 0     # sh_offset of the linked string table
        if sh_type == SHT_DYNAMIC:
            for k in range(size // (entsize or 16)):
                tag, value = struct.unpack_from("<qQ", data, offset + k * (entsize or 16))
                if tag == DT_NEEDED:
                    needed.append(_c_string(data, strings + value))
        elif sh_type == SHT_GNU_VERNEED:
            record = offset
            for _ in range(info):                                        # sh_info: the number of Verneed records
                _, count, file_name, aux, following = struct.unpack_from("<HHIII", data, record)
                library = _c_string(data, strings + file_name)
                entry = record + aux
                for _ in range(count):
                    _, _, _, name, next_aux = struct.unpack_from("<IHHII", data, entry)
                    versions.setdefault(library, []).append(_c_string(data, strings + name))
                    entry += next_aux
                if following == 0:
                    break
                record += following
    return ElfNeeds(machine, needed, versions)


def _glibc_version(name):
    """(2, 17) for "GLIBC_2.17", (2, 2, 5) for "GLIBC_2.2.5"; None for a name without a number
    (GLIBC_PRIVATE)."""
    try:
        return tuple(int(part) for part in name[len("GLIBC_"):].split("."))
    except ValueError:
        return None


def portability_problems(path):
    """What keeps the binary at ``path`` from loading on every glibc 2.17 system: one sentence
    each, naming the binary and the library or symbol version; and the GLIBC versions it needs."""
    needs = read_elf_needs(path)
    problems, glibc = [], []
    if needs.machine != EM_X86_64:
        problems.append(f"{path}: machine {needs.machine}, not x86-64 ({EM_X86_64})")
    for library in needs.needed + sorted(set(needs.versions) - set(needs.needed)):
        if library not in ALLOWED_LIBRARIES:
            problems.append(f"{path} needs the library {library}, which is not one of {', '.join(ALLOWED_LIBRARIES)}")
    for library, names in needs.versions.items():
        for name in names:
            if name.startswith(("GLIBCXX_", "CXXABI_")):
                problems.append(f"{path} needs {name} of {library}: a C++ runtime, which a glibc system may lack")
            elif name.startswith("GLIBC_"):
                version = _glibc_version(name)
                glibc.append(name)
                if version is None or version > GLIBC_NEWEST:
                    problems.append(f"{path} needs the symbol version {name} of {library}, newer than "
                                    f"GLIBC_{GLIBC_NEWEST[0]}.{GLIBC_NEWEST[1]}")
    return problems, glibc


def test_linux_binaries_need_nothing_newer_than_glibc_2_17(fmus_dir, tmp_path):
    """Every binaries/linux64 file of every FMU needs only the C library's own shared objects,
    no symbol version newer than GLIBC_2.17 and no C++ runtime (GLIBCXX_, CXXABI_).

    A newer symbol version is what makes a binary fail to load on an older system ("version
    GLIBC_2.34 not found"): the promise of the build's target x86_64-linux-gnu.2.17 (the
    manylinux2014 baseline). At least one GLIBC_2.x version must be read, so that the test
    cannot pass on a reader that finds nothing.
    """
    binaries = []
    for fmu in sorted(fmus_dir.glob("*.fmu")):
        with zipfile.ZipFile(fmu) as z:
            for name in z.namelist():
                if name.startswith("binaries/linux64/") and not name.endswith("/"):
                    binaries.append(Path(z.extract(name, tmp_path / fmu.stem)))
    assert len(binaries) >= len(DEFAULT_MODELS), f"too few linux64 binaries in {fmus_dir}: {binaries}"
    problems = []
    for binary in binaries:
        found, glibc = portability_problems(binary)
        assert any(_glibc_version(name) and _glibc_version(name)[0] == 2 for name in glibc), \
            f"no GLIBC_2.x symbol version read from {binary}: the ELF reader is broken"
        problems += found
    assert not problems, "\n".join(problems)


# ---------------------------------------------------------------------------- running the host

@dataclass
class Case:
    """One FMU unpacked into ``folder``: the host's arguments after BINARY and RESOURCES_URI."""

    model: str
    folder: Path
    guid: str
    inputs: list          # ["VR=VALUE", ...]
    outputs: list         # [output name, ...]
    output_vrs: list      # [value reference, ...]

    def arguments(self, folder=None):
        """BINARY RESOURCES_URI GUID STEPS VR=VALUE ... -- OUT_VR ..., for the FMU as seen at
        ``folder`` (inside a chroot: the path in the root), by default where it is."""
        folder = Path(folder or self.folder)
        return [str(folder / "binaries" / "linux64" / f"{self.model}.so"), (folder / "resources").as_uri(),
                self.guid, str(STEPS), *self.inputs, "--", *self.output_vrs]


def unpack(fmus_dir, model, folder):
    """The ``Case`` of the FMU ``model`` unpacked into ``folder``: its GUID, every input set to its
    value of ``INPUTS`` (which must name each one of them) and every output read."""
    with zipfile.ZipFile(fmus_dir / f"{model}.fmu") as z:
        z.extractall(folder)
    root = ET.parse(folder / "modelDescription.xml").getroot()
    variables = list(root.iter("ScalarVariable"))
    inputs = {v.get("name"): v.get("valueReference") for v in variables if v.get("causality") == "input"}
    assert set(inputs) == set(INPUTS[model]), \
        f"{model}'s inputs are {sorted(inputs)}; INPUTS names {sorted(INPUTS[model])}"
    outputs = [v for v in variables if v.get("causality") == "output"]
    return Case(model, folder, root.get("guid"), [f"{inputs[n]}={INPUTS[model][n]!r}" for n in sorted(inputs)],
                [v.get("name") for v in outputs], [v.get("valueReference") for v in outputs])


@dataclass
class Run:
    """What one run of the host printed: a row of hex floats per step, the FMU's messages and the
    CPython libraries mapped in the process ([(path, version)])."""

    rows: list
    logs: list
    pythons: list


def run_host(command, env, what):
    """Run the host (``command``, a list) with exactly the environment ``env``; its ``Run``.
    Fails, with everything it printed, unless it exits with 0."""
    proc = subprocess.run(command, capture_output=True, text=True, env=env, timeout=RUN_TIMEOUT)
    assert proc.returncode == 0, (f"{what}: the host exited with {proc.returncode}\n{shlex.join(command)}\n"
                                  f"{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
    run = Run([], [], [])
    for line in proc.stdout.splitlines():
        if line.startswith("log "):
            run.logs.append(line)
        elif line.startswith("python "):
            path, _, version = line[len("python "):].partition(" ")
            run.pythons.append((path, version))
        else:
            run.rows.append(line.split(" "))
    return run


def check_meaningful(runs):
    """The runs {model: Run} compare something: each has STEPS rows of its outputs, no message
    from the FMU (with logging off only warnings and errors are logged), a nonzero output, and the
    outputs of the ``DYNAMIC`` models change during the run."""
    for model, run in runs.items():
        assert not run.logs, f"{model} logged: {run.logs}"
        assert len(run.rows) == STEPS, f"{model}: {len(run.rows)} rows, not {STEPS}"
        values = [[float.fromhex(v) for v in row] for row in run.rows]
        assert any(v != 0.0 for row in values for v in row), f"{model}: every output is 0 at every step"
        if model in DYNAMIC:
            changing = [k for k in range(len(values[0])) if len({row[k] for row in values}) > 1]
            assert changing, f"{model}: no output changes over {STEPS} steps"


def assert_same_bits(run, expected, case, what):
    """The rows of ``run`` are those of ``expected``, string for string (hex floats: bit for bit);
    otherwise a message with how many values differ and the first of them."""
    if run.rows == expected.rows:
        return
    differing = [(step, k, a, b) for step, (row, other) in enumerate(zip(run.rows, expected.rows))
                 for k, (a, b) in enumerate(zip(row, other)) if a != b]
    message = f"{case.model}: the outputs {what} differ: {len(differing)} of {STEPS * len(case.outputs)} values"
    if len(run.rows) != len(expected.rows):
        message += f"; {len(run.rows)} rows against {len(expected.rows)}"
    if differing:
        step, k, a, b = differing[0]
        message += (f"; the first after step {step + 1}, {case.outputs[k]}: {a} ({float.fromhex(a)!r}) against "
                    f"{b} ({float.fromhex(b)!r})")
    pytest.fail(message)


def recorded_pythons(case):
    """The libpython paths the FMU's resources/python.txt names (the Python that built it, the
    third place its binary looks), resolved."""
    lines = (case.folder / "resources" / "python.txt").read_text(encoding="utf-8").splitlines()
    return [os.path.realpath(line.strip()) for line in lines if line.strip() and not line.startswith("#")]


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    """tests/fmus/fmi_host.c, built with the project's zig toolchain for glibc 2.17."""
    exe = tmp_path_factory.mktemp("fmi_host") / "fmi_host"
    command = [*zig(), "cc", "-target", HOST_TARGET, "-O1", "-o", str(exe), str(HOST_SOURCE), "-ldl"]
    proc = subprocess.run(command, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0 and exe.is_file(), f"{shlex.join(command)}:\n{proc.stderr[-3000:]}"
    return exe


# ---------------------------------------------------------------------------- a Debian 11 root

def _mount_points_under(folder):
    """The mount points at or below ``folder`` (from /proc/self/mountinfo), deepest first."""
    folder = os.path.realpath(folder)
    points = []
    with open("/proc/self/mountinfo", encoding="utf-8", errors="replace") as f:
        for line in f:
            point = re.sub(r"\\([0-7]{3})", lambda m: chr(int(m.group(1), 8)), line.split(" ")[4])  # \040: a space
            if point == folder or point.startswith(folder + "/"):
                points.append(point)
    return sorted(points, key=len, reverse=True)


def _remove_tree(folder):
    """Delete ``folder``, unmounting first what a debootstrap that was stopped may have left
    mounted inside it (/proc, /sys, the devices it binds): deleting through those mounts would
    delete the host's own files. Refuses, with the mount points, when they cannot be unmounted."""
    for point in _mount_points_under(folder):
        subprocess.run(["umount", "-l", point], capture_output=True, timeout=120)
    left = _mount_points_under(folder)
    assert not left, f"cannot delete {folder}: still mounted below it: {left}"
    shutil.rmtree(folder, ignore_errors=True)


def _root_complete(root):
    return (root / DEBIAN_LIBPYTHON.lstrip("/")).is_file() and (root / DEBIAN_STDLIB.lstrip("/")).is_file()


def debian_root():
    """The Debian 11 root at ``DEBIAN_ROOT``, built by debootstrap the first time.

    It is built into a temporary sibling folder and renamed to its place when complete, under
    a file lock, so that no run ever sees a half-built root and two never build it at once.
    Skips, saying why, only where a root cannot be made: not root, no debootstrap, no network.
    """
    if os.geteuid() != 0:
        pytest.skip("building a Debian 11 root (debootstrap) and running in it (chroot) needs root")
    if _root_complete(DEBIAN_ROOT):
        return DEBIAN_ROOT
    with locked(ROOT_CACHE / f"{DEBIAN_SUITE}.lock"):
        if _root_complete(DEBIAN_ROOT):                   # another worker or run built it meanwhile
            return DEBIAN_ROOT
        debootstrap = shutil.which("debootstrap") or next(
            (p for p in ("/usr/sbin/debootstrap", "/sbin/debootstrap") if os.access(p, os.X_OK)), None)
        if debootstrap is None:
            pytest.skip("debootstrap is not installed, so no Debian 11 root can be built: "
                        "apt-get install debootstrap")
        release = f"{DEBIAN_MIRROR}/dists/{DEBIAN_SUITE}/Release"
        try:
            with urllib.request.urlopen(release, timeout=60) as response:
                response.read(1)
        except (urllib.error.URLError, OSError) as err:
            pytest.skip(f"no network to build a Debian 11 root: {release} cannot be read ({err})")
        for stale in ROOT_CACHE.glob(f"{DEBIAN_SUITE}.part-*"):  # left by a build that was stopped
            _remove_tree(stale)
        if DEBIAN_ROOT.exists():                          # there, but not a complete root
            _remove_tree(DEBIAN_ROOT)
        part = Path(tempfile.mkdtemp(prefix=f"{DEBIAN_SUITE}.part-", dir=ROOT_CACHE))
        part.chmod(0o755)
        log = ROOT_CACHE / f"{DEBIAN_SUITE}.log"
        command = [debootstrap, "--variant=minbase", f"--include={','.join(DEBIAN_PACKAGES)}", DEBIAN_SUITE,
                   str(part), DEBIAN_MIRROR]
        try:
            with open(log, "w") as out:
                proc = subprocess.run(command, stdout=out, stderr=subprocess.STDOUT, timeout=3600)
            tail = log.read_text(errors="replace")[-3000:]
            assert proc.returncode == 0, f"{shlex.join(command)} failed ({proc.returncode}):\n{tail}"
            assert _root_complete(part), f"the root built lacks {DEBIAN_LIBPYTHON} or {DEBIAN_STDLIB}:\n{tail}"
            assert not _mount_points_under(part), f"debootstrap left mounts in {part}"
            part.rename(DEBIAN_ROOT)
        finally:
            if part.exists():
                _remove_tree(part)
    return DEBIAN_ROOT


def same_file_in_root(root, path, other):
    """``path`` and ``other``, both as seen inside ``root``, are the same file: the loader reports
    the library by the folder its cache names (/lib/x86_64-linux-gnu in a merged-/usr root)."""
    try:
        return os.path.samefile(root / path.lstrip("/"), root / other.lstrip("/"))
    except OSError:
        return False


@pytest.mark.slow
def test_fmus_give_the_same_bits_in_a_debian_11_root_with_its_python_3_9(fmus_dir, host):
    """The four FMUs of the default system, with the host, copied into a Debian 11 root (glibc
    2.31, its Python 3.9 installed as libpython3.9 alone, no python3 executable) and run there
    with chroot and an environment of only PATH=/usr/bin:/bin, print the same outputs, bit for
    bit, over 400 steps, as the same host with the same inputs on the build machine, where the
    binary takes the build's Python (resources/python.txt).

    In the root neither the build's libpython nor a python3 exists, so the binary must take the
    Debian library from the loader's search path. Which Python each run really used is what the
    host prints last: every libpython mapped into its process (dl_iterate_phdr, so no /proc is
    needed in the root) and that library's own Py_GetVersion. The root must have used
    /usr/lib/x86_64-linux-gnu/libpython3.9.so.1.0 at 3.9.x, the build machine the build's
    library: a run that found another Python (or two) would say so.
    """
    root = debian_root()
    stage = Path(tempfile.mkdtemp(prefix="testbed-travel-", dir=root / "tmp"))
    try:
        inside = Path("/") / stage.relative_to(root)                # the stage as seen in the root
        shutil.copy2(host, stage / "fmi_host")
        env = {"PATH": "/usr/bin:/bin"}
        chroot = shutil.which("chroot") or "/usr/sbin/chroot"
        here, there = {}, {}
        for model in DEFAULT_MODELS:
            case = unpack(fmus_dir, model, stage / model)
            here[model] = run_host([str(stage / "fmi_host"), *case.arguments()], env, f"{model} on the build machine")
            there[model] = run_host([chroot, str(root), str(inside / "fmi_host"), *case.arguments(inside / model)],
                                    env, f"{model} in the Debian 11 root")
            assert there[model].pythons and all(same_file_in_root(root, path, DEBIAN_LIBPYTHON)
                                                and version.startswith("3.9.")
                                                for path, version in there[model].pythons), \
                f"{model} in the Debian 11 root did not run on its Python 3.9 alone: {there[model].pythons}"
            built = recorded_pythons(case)
            assert here[model].pythons and all(not built or os.path.realpath(path) == built[0]
                                               for path, _ in here[model].pythons), \
                f"{model} on the build machine did not run on the build's Python {built}: {here[model].pythons}"
            assert_same_bits(there[model], here[model], case, "in the Debian 11 root")
        check_meaningful(here)
        check_meaningful(there)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


# ---------------------------------------------------------------------------- other Pythons

def offered_pythons():
    """{minor: installation folder} of pyenv's Pythons of OFFERED_MINORS that have a shared libpython
    (the newest patch release of each); the binary can only use a Python that has one."""
    found = {}
    for minor in OFFERED_MINORS:
        folders = sorted((Path(p) for p in glob.glob(str(PYENV_VERSIONS / f"3.{minor}.*"))
                          if (Path(p) / "bin" / "python3").exists()
                          and (Path(p) / "lib" / f"libpython3.{minor}.so.1.0").is_file()),
                         key=lambda p: [int(x) if x.isdigit() else -1 for x in p.name.split(".")])
        if folders:
            found[minor] = folders[-1]
    return found


def hidden_places(cases):
    """(folders, files) to cover in the mount namespace so that the build's Python and the
    distribution's libpython cannot be found: the installation of the Python running the tests
    (sys.base_prefix: the build's), every libpython3 library of the distribution's and
    /usr/local's library folders, and each library the FMUs' resources/python.txt names, if it is
    elsewhere; every path resolved (a mount covers the file a link leads to)."""
    folders = {os.path.realpath(sys.base_prefix)}
    files = set()
    recorded = [path for case in cases for path in recorded_pythons(case)]
    patterns = ("/usr/lib/x86_64-linux-gnu/libpython3*.so*", "/usr/lib/libpython3*.so*",
                "/usr/local/lib/libpython3*.so*")
    for path in [p for pattern in patterns for p in glob.glob(pattern)] + recorded:
        real = os.path.realpath(path)
        if os.path.isfile(real) and not any(real.startswith(folder + "/") for folder in folders):
            files.add(real)
    return sorted(folders), sorted(files)


def in_namespace(command, folders, files, empty):
    """``command`` run in a new mount namespace (unshare -m, private propagation: nothing is seen
    outside it) where each of ``folders`` is covered by an empty tmpfs and each of ``files`` by the
    empty file ``empty``."""
    script = ["set -e"]
    script += [f"mount -t tmpfs -o ro,size=4k tmpfs {shlex.quote(folder)}" for folder in folders]
    script += [f"mount --bind {shlex.quote(str(empty))} {shlex.quote(path)}" for path in files]
    script.append('exec "$@"')
    return [UNSHARE, "-m", "--propagation", "private", "/bin/sh", "-c", "\n".join(script), "sh", *command]


@pytest.mark.slow
def test_fmus_give_the_same_bits_on_each_python_found_on_the_path(fmus_dir, host, tmp_path):
    """With the build's Python and the distribution's libpython3.11 hidden (a mount namespace:
    an empty tmpfs over the build's installation, an empty file over each library), each of
    pyenv's Pythons 3.9 to 3.13 but the build's (at least two of them must be installed) put first on
    the PATH is what the binary finds (the libpython beside that python3), and the four FMUs give
    the same outputs, bit for bit, over 400 steps, on each as on the build's Python unhidden.

    Each run must report the offered version's library alone (the host prints the libpython
    mapped in its process). The hiding itself is checked: with nothing offered, the binary finds
    no Python at all. And a TESTBED_PYTHON naming a file that does not exist makes
    fmi2Instantiate fail with a message naming TESTBED_PYTHON and that path: when it is set,
    nothing else is tried.
    """
    if os.geteuid() != 0 or UNSHARE is None:
        pytest.skip("a mount namespace (unshare -m) needs root and util-linux's unshare")
    probe = subprocess.run([UNSHARE, "-m", "--propagation", "private", "true"], capture_output=True, text=True,
                           timeout=RUN_TIMEOUT)
    if probe.returncode != 0:
        pytest.skip(f"unshare -m is not permitted here: {probe.stderr.strip()}")
    offered = offered_pythons()
    if len(offered) < 2:
        pytest.skip(f"needs at least two of Python 3.{', 3.'.join(map(str, OFFERED_MINORS))} under {PYENV_VERSIONS} "
                    f"(with their shared library); found: {sorted(offered.values()) or 'none'}")
    cases = {model: unpack(fmus_dir, model, tmp_path / model) for model in DEFAULT_MODELS}
    folders, files = hidden_places(cases.values())
    empty = tmp_path / "empty"
    empty.write_bytes(b"")
    base_env = {"PATH": "/usr/bin:/bin"}

    unhidden = {model: run_host([str(host), *case.arguments()], base_env, f"{model} on the build's Python")
                for model, case in cases.items()}
    check_meaningful(unhidden)

    plant = cases["Plant"]
    proc = subprocess.run(in_namespace([str(host), *plant.arguments()], folders, files, empty), capture_output=True,
                          text=True, env=base_env, timeout=RUN_TIMEOUT)
    assert proc.returncode == 1 and "fmi2Instantiate failed" in proc.stdout, \
        (f"with {folders + files} hidden and nothing offered, a Python was still found (or the host failed "
         f"otherwise):\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")

    missing = tmp_path / "no-such-python" / "bin" / "python3"
    proc = subprocess.run(in_namespace([str(host), *plant.arguments()], folders, files, empty), capture_output=True,
                          text=True, env={**base_env, "TESTBED_PYTHON": str(missing)}, timeout=RUN_TIMEOUT)
    message = [line for line in proc.stdout.splitlines() if line.startswith("log ")]
    assert proc.returncode == 1 and "fmi2Instantiate failed" in proc.stdout, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert any("TESTBED_PYTHON" in line and str(missing) in line for line in message), \
        f"fmi2Instantiate's message does not name TESTBED_PYTHON and {missing}: {message}"

    for minor, folder in offered.items():
        env = {"PATH": f"{folder / 'bin'}:/usr/bin:/bin"}
        library = os.path.realpath(folder / "lib" / f"libpython3.{minor}.so.1.0")
        for model, case in cases.items():
            run = run_host(in_namespace([str(host), *case.arguments()], folders, files, empty), env,
                           f"{model} on {folder.name}")
            assert [os.path.realpath(path) for path, _ in run.pythons] == [library], \
                f"{model}: Python {folder.name} offered on the PATH, but the process mapped {run.pythons}"
            assert run.pythons[0][1].startswith(f"3.{minor}."), run.pythons
            assert not run.logs, f"{model} on {folder.name} logged: {run.logs}"
            assert_same_bits(run, unhidden[model], case, f"on Python {folder.name} and on the build's")
