"""Build the four FMUs into ``fmus/`` as sealed units.

    python -m antenna_testbed.components.fmu.build [DEST]

Each FMU carries, under ``resources/``, its own copy of the code it runs, as one
package whose name is derived from the model and a hash of everything the build puts
in (``testbed_plant_3f9a0c1d2e4b``): the parameter table, the clock and units, the
model's core, its slave class, and the part of pythonfmu the slave runs on
(``components/fmu/slaves/_pythonfmu.py``, replaced by a copy of those pythonfmu modules).
All imports inside the package are relative, so an FMU never runs a host's module of a
common name (``components``, ``pythonfmu``), another of the four FMUs' code, or another
build's: two builds that differ in anything have different package names. The entry
module the FMU's binary runs (``resources/<package>_fmu.py``, named in
``resources/slavemodule.txt``) imports the slave class from that package.

The GUID is derived from the same hash: a rebuild from the same sources gives the same
GUID, any change a new one.

The binaries (``binaries/linux64/<model>.so``, ``binaries/win64/<model>.dll``) are
``components/fmu/native/fmu_binary.c``, cross-built here by the zig toolchain of the PyPI
package ``ziglang`` (``TARGETS``): the same bytes whatever machine builds them, for glibc
2.17 and newer and for Windows x86-64. They run the slave through the Python C API of any
CPython 3.9 or newer, the host's in a Python host, and elsewhere one they find
(docs/INTEROP.md); ``resources/python.txt`` names the Python that built the FMU, one of
the places they look.
"""

import hashlib
import json
import os
import re
import subprocess
import sys
import sysconfig
import tempfile
import uuid
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from xml.dom.minidom import parseString
from xml.etree.ElementTree import tostring

from .. import __version__
from ..cores import parameters
from ..design import lqg_design
from .slaves import _pythonfmu as runtime

HERE = Path(__file__).resolve().parent
SOURCE = HERE.parent
"""``components/``: an FMU carries a copy of the part of it that its model runs, in the same layout."""
NATIVE_SOURCE = HERE / "native" / "fmu_binary.c"

MODELS = {
    # model: (slave module, core modules)
    "Plant": ("plant_fmu", ("plant", "_linalg")),
    "RateLoop": ("rate_loop_fmu", ("rate_loop",)),
    "PositionController": ("position_fmu", ("position",)),
    "Backlash": ("backlash_fmu", ("backlash",)),
    "LQGRateLoop": ("lqg_rate_loop_fmu", ("lqg", "_linalg")),
    "Wind": ("wind_fmu", ("wind",)),
}
DEFAULT_MODELS = ("Plant", "RateLoop", "PositionController", "Backlash")
"""What ``build_fmus`` builds unless told otherwise: the four FMUs of the default system
(fmus/testbed.ssp). LQGRateLoop and Wind (issue 12, docs/LQG.md) are built when asked for."""

DESIGNED = {"LQGRateLoop": lqg_design}
"""Models whose core needs a design computed at build time (NumPy, SciPy): the module of
``components.design`` whose ``data_module(params)`` writes the FMU's ``cores/_design.py``."""
COMMON = ("__init__", "cores/__init__", "cores/clock", "cores/parameters", "cores/units", "fmu/__init__")
"""Modules of ``components`` every FMU carries (besides its cores and its slave), by path."""

SLAVES_COMMON = ("__init__", "_base")
"""Modules of ``components.fmu.slaves`` every FMU carries."""

BUILT = "fmu/_build.py"
"""The module a build writes into each FMU's package (``components.fmu._build``)."""

ENTRY = '''\"\"\"FMU {model}, build {build}: its slave class, from the package beside this file.\"\"\"

import hashlib
import importlib
import importlib.util
import os
import sys

PACKAGE = {package!r}
FILES = {files!r}
\"\"\"sha256 of the package's Python files as built (components.fmu.build.files_digest).\"\"\"


def _package():
    \"\"\"The name under which this FMU's own copy of the package is imported.

    The package is imported under its build name, shared by every instance of this build
    in the process; a copy whose files differ from the build's (edited inside the FMU)
    is imported under a name of its own, so that each FMU runs the code it carries.
    The FMU's binary puts the FMU's resources folder first on sys.path while it runs this
    file, once per process and folder.
    \"\"\"
    resources = next(r for r in (sys.path[0], os.path.dirname(os.path.abspath(__file__)))
                     if os.path.isdir(os.path.join(r, PACKAGE)))
    folder = os.path.join(resources, PACKAGE)
    digest = _files_digest(folder)
    name = PACKAGE if digest == FILES else PACKAGE + "_" + digest[:12]
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, os.path.join(folder, "__init__.py"),
                                                      submodule_search_locations=[folder])
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        try:
            spec.loader.exec_module(module)
        except BaseException:
            del sys.modules[name]
            raise
    return name


def _unloadable(name, err):
    \"\"\"A slave class whose instantiation fails with the reason the FMU's code cannot be imported.\"\"\"
    reason = f"the code of this FMU cannot be imported: {{type(err).__name__}}: {{err}}"
    try:
        base = importlib.import_module(name + ".fmu.slaves._pythonfmu").Fmi2Slave
    except BaseException:
        sys.stderr.write(f"{{PACKAGE}}: {{reason}}\\n")
        raise err

    class Unloadable(base):
        _unloadable = True      # the FMU's binary tries the import again at the next instantiation

        def __init__(self, **kwargs):
            raise ImportError(reason)

        def do_step(self, current_time, step_size):
            return False
    return Unloadable


def _files_digest(folder):
    h = hashlib.sha256()
    paths = []
    for root, dirs, files in os.walk(folder):
        dirs[:] = [d for d in dirs if d != "__pycache__"]
        paths += [os.path.join(root, f) for f in files if f.endswith(".py")]
    for path in sorted(paths, key=lambda p: os.path.relpath(p, folder).replace(os.sep, "/")):
        with open(path, "rb") as f:
            h.update(os.path.relpath(path, folder).replace(os.sep, "/").encode() + b"\\0" + f.read() + b"\\0")
    return h.hexdigest()


try:
    _name = _package()
    {model} = getattr(importlib.import_module(_name + ".fmu.slaves.{slave}"), {model!r})
except Exception as _err:
    {model} = _unloadable(locals().get("_name", PACKAGE), _err)
globals()[{model!r}] = {model}

'''
"""The entry module of an FMU (``resources/<package>_fmu.py``, named in slavemodule.txt)."""

_ABSOLUTE = re.compile(r"^\s*(?:from|import)\s+(components|pythonfmu)\b", re.MULTILINE)


class BuildError(RuntimeError):
    """An FMU that cannot be built; the message says what is missing."""


@dataclass
class Build:
    """What ``build_fmus`` wrote: {model: path}, and notes for the user (what the FMUs need)."""

    fmus: dict
    notes: list = field(default_factory=list)


def python_binding():
    """The path of the shared libpython of the running Python, or None (built without --enable-shared).

    A build records it in ``resources/python.txt``: the binary tries it third (after the Python of
    the host process and ``TESTBED_PYTHON``), before it looks on the PATH and the loader's path."""
    soname = sysconfig.get_config_var("INSTSONAME") or \
        f"libpython{sys.version_info.major}.{sys.version_info.minor}.so.1.0"
    for folder in (sysconfig.get_config_var("LIBDIR"), sys.base_prefix + "/lib"):
        if folder and (Path(folder) / soname).is_file():
            return str(Path(folder) / soname)
    return None


def _pythonfmu_folder():
    import pythonfmu

    return Path(pythonfmu.__file__).resolve().parent


def _snake(model):
    return re.sub(r"(?<=[a-z0-9])(?=[A-Z])|(?<=[A-Z])(?=[A-Z][a-z])", "_", model).lower()


def _stage_package(model, dest, start_values, design=None):
    """Copy the package of ``model`` into the folder ``dest``; return its files {relative path: bytes}.

    A model of ``DESIGNED`` gets ``_design.py``, its design computed from the parameter table
    (with ``design``, {component: {name: SI value}}, applied) by the module ``DESIGNED`` names.
    """
    slave, cores = MODELS[model]
    files = {}
    for rel in COMMON + tuple(f"cores/{name}" for name in cores):
        files[f"{rel}.py"] = (SOURCE / f"{rel}.py").read_bytes()
    if model in DESIGNED:
        files["cores/_design.py"] = DESIGNED[model].data_module(design)
    elif design:
        raise BuildError(f"{model} has no design to compute; models with one: {', '.join(DESIGNED)}")
    for name in SLAVES_COMMON + (slave,):
        files[f"fmu/slaves/{name}.py"] = (HERE / "slaves" / f"{name}.py").read_bytes()
    # the part of pythonfmu the slaves import: the same modules, as a subpackage
    src = _pythonfmu_folder()
    shim = (HERE / "slaves" / "_pythonfmu.py").read_text()
    for name in runtime.RUNTIME_MODULES:
        if name == "__init__":
            text = re.sub(r"^from pythonfmu\.", "from .", shim, flags=re.MULTILINE).encode()
        else:
            text = (src / f"{name}.py").read_bytes()
        files[f"fmu/slaves/_pythonfmu/{name}.py"] = text
    files[BUILT] = b""       # written below, with the hash of everything else
    for rel, data in files.items():
        if rel == BUILT:
            continue
        hit = _ABSOLUTE.search(data.decode())
        if hit:
            raise BuildError(f"{model}: {rel} imports {hit.group(1)!r} by its global name; the code an FMU "
                             f"carries must import its own modules relatively")
    return files


def _hash(model, files, start_values, binary):
    h = hashlib.sha256()
    h.update(model.encode())
    for rel in sorted(files):
        h.update(rel.encode() + b"\0" + files[rel] + b"\0")
    h.update(json.dumps(start_values, sort_keys=True).encode())
    h.update(binary)
    return h.hexdigest()


def _build_module(model, digest, start_values, guid):
    return (f'"""What the build baked into this copy of the package (antenna-testbed-fmi {__version__})."""\n\n'
            f"MODEL = {model!r}\n"
            f"BUILD = {digest!r}\n"
            f"GUID = {str(guid)!r}\n"
            f"START_VALUES = {start_values!r}\n").encode()


TARGETS = {
    # FMI 2.0 platform folder: (zig target, file suffix, libraries)
    "linux64": ("x86_64-linux-gnu.2.17", ".so", ("-ldl", "-lpthread")),
    "win64": ("x86_64-windows-gnu", ".dll", ("-ladvapi32",)),
}
"""The binaries every FMU carries: Linux x86-64 for glibc 2.17 and newer (the manylinux2014
baseline), Windows x86-64. Both are cross-built from components/fmu/native/fmu_binary.c by the zig
toolchain of the PyPI package ``ziglang`` (a dependency of this project): the same bytes whatever
machine builds them (docs/INTEROP.md, "Giving the FMUs to someone else")."""

ZIG_FLAGS = ("-shared", "-O2", "-fvisibility=hidden", "-fno-sanitize=all", "-s")


def zig():
    """The command of the zig toolchain (``python -m ziglang``); BuildError when it is not installed."""
    import importlib.util

    if importlib.util.find_spec("ziglang") is None:
        raise BuildError("the FMUs' binaries are built with the zig toolchain of the PyPI package ziglang, which "
                         "this Python does not have: pip install ziglang (it is a dependency of this project: "
                         "pip install -e . installs it)")
    return [sys.executable, "-m", "ziglang"]


def compile_binaries(folder):
    """Cross-build components/fmu/native/fmu_binary.c for every platform of ``TARGETS`` into ``folder``;
    returns {platform: path}. BuildError, with the compiler's message, when a build fails."""
    folder = Path(folder)
    out = {}
    for platform, (target, suffix, libraries) in TARGETS.items():
        path = folder / f"fmu_binary_{platform}{suffix}"
        fpic = ("-fPIC",) if suffix == ".so" else ()
        cmd = [*zig(), "cc", "-target", target, *ZIG_FLAGS, *fpic, "-o", str(path), str(NATIVE_SOURCE), *libraries]
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
        except (OSError, subprocess.TimeoutExpired) as err:
            raise BuildError(f"the zig toolchain could not build the {platform} binary: {err}") from None
        if proc.returncode != 0 or not path.is_file():
            raise BuildError(f"building the {platform} binary failed: {' '.join(cmd)}: "
                             f"{(proc.stderr or proc.stdout).strip()[-2000:]}")
        out[platform] = path
    return out


def _model_description(model, resources, package, guid):
    """modelDescription.xml, from the slave class as packaged (imported from the staged copy)."""
    import importlib

    slave, _ = MODELS[model]
    sys.path.insert(0, str(resources))
    try:
        module = importlib.import_module(f"{package}.fmu.slaves.{slave}")
        instance = getattr(module, model)(instance_name="build", resources=str(resources))
        instance.guid = guid
        xml = instance.to_xml()
    finally:
        if str(resources) in sys.path:
            sys.path.remove(str(resources))
        for name in [m for m in sys.modules if m == package or m.startswith(package + ".")]:
            del sys.modules[name]
    return parseString(tostring(xml, "UTF-8")).toprettyxml(encoding="UTF-8")


def build_fmu(model, dest, start_values=None, binaries=None, design=None):
    """Build ``<dest>/<model>.fmu``; return its path.

    ``start_values`` ({parameter: SI value}) become the FMU's start values (checked
    against the table). ``binaries`` ({platform: path}, ``compile_binaries``) are the
    FMU's binaries, compiled here when not given. ``design`` ({component: {name: SI value}})
    changes the values a designed model's design is computed from (LQGRateLoop: LQGDesign,
    Plant, Wind).
    """
    if model not in MODELS:
        raise BuildError(f"unknown model {model!r}; allowed: {', '.join(MODELS)}")
    start_values = {name: parameters.check(model, name, value) for name, value in (start_values or {}).items()}
    dest = Path(dest)
    with tempfile.TemporaryDirectory(prefix=f"testbed_build_{model}_") as tmp:
        tmp = Path(tmp)
        if binaries is None:
            (tmp / "binaries").mkdir()
            binaries = compile_binaries(tmp / "binaries")
        missing = sorted(set(TARGETS) - set(binaries))
        if missing:
            raise BuildError(f"{model}: no binary for {', '.join(missing)}; every FMU carries one for each of "
                             f"{', '.join(TARGETS)}")
        files = _stage_package(model, tmp, start_values, design)
        digest = _hash(model, files, start_values, b"".join(Path(binaries[p]).read_bytes() for p in TARGETS))
        package = f"testbed_{_snake(model)}_{digest[:12]}"
        guid = uuid.uuid5(uuid.NAMESPACE_URL, f"urn:antenna-testbed-fmi:{model}:{digest}")
        files[BUILT] = _build_module(model, digest, start_values, guid)
        resources = tmp / "resources"
        for rel, data in files.items():
            path = resources / package / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
        entry = f"{package}_fmu"
        slave, _ = MODELS[model]
        (resources / f"{entry}.py").write_text(ENTRY.format(
            model=model, build=digest[:12], package=package, slave=slave, files=files_digest(files)))
        (resources / "slavemodule.txt").write_text(entry)
        (resources / "python.txt").write_text(_python_record())
        description = _model_description(model, resources, package, guid)
        part = temporary_beside(dest / f"{model}.fmu")
        try:
            with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as z:
                z.writestr("modelDescription.xml", description)
                for platform, (_, suffix, _) in TARGETS.items():
                    z.write(binaries[platform], f"binaries/{platform}/{model}{suffix}")
                for path in sorted(resources.rglob("*")):
                    if path.is_file() and "__pycache__" not in path.parts:
                        z.write(path, path.relative_to(tmp).as_posix())
            final = dest / f"{model}.fmu"
            part.replace(final)
        except BaseException:
            part.unlink(missing_ok=True)
            raise
    return final


def temporary_beside(path):
    """A new file beside ``path`` under a name of its own (two writers into one folder at once never
    share it), with the permissions a new file gets (mkstemp's are private): what the builds and the
    result files are written into before they are renamed into place."""
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    umask = os.umask(0)
    os.umask(umask)
    os.fchmod(fd, 0o666 & ~umask)
    os.close(fd)
    return Path(name)


def _python_record():
    """resources/python.txt: the libpython of the Python that built the FMU, the third place its
    binary looks (components/fmu/native/fmu_binary.c, 1.c)."""
    path = python_binding()
    return ("# the shared library of the Python that built this FMU; its binary tries it after the Python\n"
            "# of the host process and TESTBED_PYTHON (docs/INTEROP.md, 'Giving the FMUs to someone else')\n"
            + (f"{path}\n" if path else ""))


def build_fmus(dest, start_values=None, models=None, designs=None):
    """Build the four FMUs of the default system (or ``models``) into ``dest``; returns a ``Build``.

    ``start_values`` maps model to {parameter: SI value} baked in as start values;
    ``designs`` maps a designed model to the values its design is computed from (build_fmu).
    """
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    start_values = start_values or {}
    designs = designs or {}
    models = list(DEFAULT_MODELS) if models is None else list(models)
    unknown = (set(start_values) | set(models) | set(designs)) - set(MODELS)
    if unknown:
        raise BuildError(f"unknown model(s) {', '.join(sorted(unknown))}; allowed: {', '.join(MODELS)}")
    path = python_binding()
    notes = ["the FMUs run in any CPython 3.9 or newer: in a Python host, the host's; elsewhere the first found "
             "of TESTBED_PYTHON, "
             + (f"the Python that built them ({path}), " if path else "")
             + "each python3 on the PATH, and libpython3.13 to 3.9 on the loader's path (docs/INTEROP.md)"]
    with tempfile.TemporaryDirectory(prefix="testbed_native_") as tmp:
        binaries = compile_binaries(tmp)
        fmus = {model: build_fmu(model, dest, start_values.get(model), binaries, designs.get(model)) for model in models}
    return Build(fmus, notes)


def sources_digest(model):
    """sha256 of the Python files an FMU of ``model`` built from this checkout carries, without
    what the build writes (``fmu/_build.py``): ``fmu_sources_digest`` of such an FMU."""
    files = _stage_package(model, None, {})
    files.pop(BUILT)
    return files_digest(files)


def fmu_sources_digest(fmu):
    """``sources_digest`` of the code an FMU (a path, or its bytes) carries; None if it is not of this layout."""
    import io

    try:
        with zipfile.ZipFile(io.BytesIO(fmu) if isinstance(fmu, bytes) else fmu) as z:
            package = z.read("resources/slavemodule.txt").decode().strip()[:-len("_fmu")]
            prefix = f"resources/{package}/"
            files = {n[len(prefix):]: z.read(n) for n in z.namelist()
                     if n.startswith(prefix) and n.endswith(".py") and n != prefix + BUILT}
    except (KeyError, zipfile.BadZipFile, OSError):
        return None
    return files_digest(files) if files else None


def files_digest(files):
    """sha256 of a package's Python files {relative path: bytes}, as an FMU's entry module computes it."""
    h = hashlib.sha256()
    for rel in sorted(r for r in files if r.endswith(".py")):
        h.update(rel.encode() + b"\0" + files[rel] + b"\0")
    return h.hexdigest()


if __name__ == "__main__":
    # python -m antenna_testbed.components.fmu.build [DEST [MODEL ...]]   (default: fmus/, the four of the default system)
    target = Path(sys.argv[1]) if len(sys.argv) > 1 else SOURCE.parent / "fmus"
    result = build_fmus(target, models=sys.argv[2:] or None)
    for name, path in result.fmus.items():
        print(f"built {path}")
    for note in result.notes:
        print(f"note: {note}")
