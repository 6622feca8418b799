"""Packages edited for tests: what a user, a broken build or an adversary might hand the master."""

import zipfile
from pathlib import Path


def tamper(ssp, dest, component, module, edit):
    """A copy of the package ``ssp`` whose ``component`` FMU carries ``module`` (a path inside its
    package, e.g. "cores/rate_loop.py") edited by ``edit(text) -> text``."""
    with zipfile.ZipFile(ssp) as src, zipfile.ZipFile(dest, "w") as out:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == f"resources/{component}.fmu":
                inner = Path(dest).parent / f"{component}.fmu"
                inner.write_bytes(data)
                edited = Path(dest).parent / f"{component}.edited.fmu"
                with zipfile.ZipFile(inner) as fmu, zipfile.ZipFile(edited, "w") as new:
                    hits = 0
                    for f in fmu.infolist():
                        body = fmu.read(f)
                        if f.filename.startswith("resources/") and f.filename.split("/", 2)[-1] == module:
                            edited_text = edit(body.decode())
                            assert edited_text != body.decode(), f"the edit changed nothing in {module}"
                            body = edited_text.encode()
                            hits += 1
                        new.writestr(f, body)
                    assert hits == 1, f"{module} not found once in {component}.fmu"
                data = edited.read_bytes()
            out.writestr(item, data)
    return dest
