"""Build the four FMUs (and the system's SSP package) into ``fmus/``.

    python -m components.build [DEST]

Only ``components/`` travels inside each FMU (under ``resources/``); the FMUs
import nothing from the rest of the repository.
"""

import hashlib
import shutil
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
SLAVES = {
    "Plant": HERE / "slaves" / "plant_fmu.py",
    "RateLoop": HERE / "slaves" / "rate_loop_fmu.py",
    "PositionController": HERE / "slaves" / "position_fmu.py",
    "Backlash": HERE / "slaves" / "backlash_fmu.py",
}


def _staged_components(tmp):
    """A copy of components/ without caches and build-only files."""
    dest = Path(tmp) / "components"
    shutil.copytree(HERE, dest, ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "build.py", "linear.py", "README.md"))
    return dest


def build_fmus(dest):
    """Build Plant.fmu, RateLoop.fmu, PositionController.fmu and Backlash.fmu into ``dest``.

    Returns {name: path}. An FMU is written to a temporary name first and moved into
    place only when complete, so a failed build never leaves a half-written file.
    """
    from pythonfmu.builder import FmuBuilder

    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    out = {}
    with tempfile.TemporaryDirectory(prefix="testbed_build_") as tmp:
        staged = _staged_components(tmp)
        for name, script in SLAVES.items():
            target = Path(tmp) / f"{name}.fmu"
            FmuBuilder.build_FMU(script, dest=target, project_files=[staged])
            final = dest / f"{name}.fmu"
            shutil.move(str(target), str(final))
            out[name] = final
    return out


def file_digest(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


if __name__ == "__main__":
    target = Path(sys.argv[1]) if len(sys.argv) > 1 else HERE.parent / "fmus"
    for name, path in build_fmus(target).items():
        print(f"built {path}")
