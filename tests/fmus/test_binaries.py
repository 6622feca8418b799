"""The FMUs' binaries are the same bytes whatever machine builds them (docs/INTEROP.md, "How the
binaries are built"), and every FMU carries one for each platform.

Two builds of components/fmu/native/fmu_binary.c from copies in different folders, each with a
cache of its own (so that neither reuses the other's output), give identical files: no path,
time or machine detail enters the binaries. The built FMUs carry exactly those files.
"""

import hashlib
import os
import shutil
import subprocess
import zipfile

import pytest

from antenna_testbed.components.fmu import build
from antenna_testbed.components.fmu.build import DEFAULT_MODELS, MODELS, TARGETS


def compile_copy(folder, cache):
    """components/fmu/native/fmu_binary.c copied into ``folder`` and built there with build.TARGETS."""
    folder.mkdir(parents=True)
    source = folder / "fmu_binary.c"
    shutil.copy(build.NATIVE_SOURCE, source)
    out = {}
    for platform, (target, suffix, libraries) in TARGETS.items():
        path = folder / f"fmu_binary{suffix}"
        fpic = ("-fPIC",) if suffix == ".so" else ()
        env = dict(os.environ, ZIG_LOCAL_CACHE_DIR=str(cache))
        subprocess.run([*build.zig(), "cc", "-target", target, *build.ZIG_FLAGS, *fpic, "-o", path.name,
                        source.name, *libraries], cwd=folder, env=env, check=True, capture_output=True, timeout=900)
        out[platform] = path.read_bytes()
    return out


def test_two_builds_in_different_folders_give_the_same_bytes(tmp_path):
    first = compile_copy(tmp_path / "one" / "a é", tmp_path / "cache1")
    second = compile_copy(tmp_path / "two" / "deeper" / "b", tmp_path / "cache2")
    for platform in TARGETS:
        assert len(first[platform]) > 10_000
        assert first[platform] == second[platform], f"the {platform} binary depends on where it was built"
        assert b"/tmp" not in first[platform] and str(tmp_path).encode() not in first[platform]


def test_build_fmus_puts_the_same_binaries_into_every_fmu(fmus_dir):
    digests = {platform: set() for platform in TARGETS}
    for model in MODELS:
        with zipfile.ZipFile(fmus_dir / f"{model}.fmu") as z:
            names = set(z.namelist())
            for platform, (_, suffix, _) in TARGETS.items():
                name = f"binaries/{platform}/{model}{suffix}"
                assert name in names, f"{model}.fmu has no {name}"
                digests[platform].add(hashlib.sha256(z.read(name)).hexdigest())
            assert not any(n.startswith("binaries/") and n.count("/") == 2 and
                           n.split("/")[2] not in (f"{model}.so", f"{model}.dll") for n in names), sorted(names)
    for platform, found in digests.items():
        assert len(found) == 1, f"the {platform} binaries of the FMUs differ: {found}"


def test_a_build_without_the_toolchain_says_how_to_get_it(monkeypatch, tmp_path):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "ziglang" else real(name, *a))
    with pytest.raises(build.BuildError, match="pip install ziglang"):
        build.build_fmus(tmp_path, models=list(DEFAULT_MODELS[:1]))
    assert not list(tmp_path.glob("*.fmu"))
