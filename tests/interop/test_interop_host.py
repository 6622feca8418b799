"""What an FMU's embedded interpreter needs: the standard library and the code the FMU carries,
under a name of its own."""

import json
import subprocess
import sys
import zipfile

import pytest

from antenna_testbed.components.fmu.build import MODELS


CODE = r"""
import importlib, json, sys
res, module, cls = sys.argv[1], sys.argv[2], sys.argv[3]
sys.path.insert(0, res)                      # what pythonfmu does with the FMU's resources/
slave = getattr(importlib.import_module(module), cls)(instance_name="x", resources=res)
slave.setup_experiment(0.0, None, None)
slave.enter_initialization_mode()
slave.exit_initialization_mode()
reals = [v.value_reference for v in slave.vars.values() if type(v).__name__ == "Real"]
outs = []
for k in range(50):
    assert slave.do_step(k * 0.005, 0.005)
    outs.append(slave.get_real(reals))
package = module[:-len("_fmu")]
own = {package, module}
foreign = sorted({m.split(".")[0] for m in sys.modules} - set(sys.stdlib_module_names) - own - {"__main__"})
print(json.dumps({"foreign": foreign, "n": len(outs), "own": sorted(own & set(sys.modules))}))
"""


@pytest.mark.parametrize("name", tuple(MODELS))
def test_the_fmu_code_runs_on_the_standard_library_alone(fmus_dir, tmp_path, name):
    """-I -S: no site-packages, no PYTHONPATH, no user site; only resources/ on the path."""
    with zipfile.ZipFile(fmus_dir / f"{name}.fmu") as z:
        z.extractall(tmp_path)
    res = tmp_path / "resources"
    module = (res / "slavemodule.txt").read_text().strip()
    proc = subprocess.run([sys.executable, "-I", "-S", "-c", CODE, str(res), module, name],
                          cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    # nothing but the standard library and the FMU's own package: no 'components', no 'pythonfmu'
    assert out["foreign"] == [] and out["n"] == 50
    assert out["own"] == sorted([module, module[:-len("_fmu")]])
