"""The built wheel carries everything a run needs: installed into a clean venv, it loads the
shipped configuration and both aerodynamic tables (package data of ``sim_core.data``)."""

import shutil
import subprocess
import sys
import sysconfig
import venv
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_CHECK = """
import sys
from pathlib import Path
import sim_core
from sim_core import build_model, load_config
here = Path(sim_core.__file__).resolve()
assert str(here).startswith(sys.prefix), (here, sys.prefix)  # the wheel's copy, not the checkout
cfg = load_config()
for name in ("flat_plate_360.csv", "flat_plate_360_gentle.csv"):
    m = build_model(cfg.replace(**{"aero.table_file": name}))
    assert m.table.shape[1] == 4 and len(m.table) > 300, (name, m.table.shape)
print("ok", here.parent)
"""


def test_wheel_installs_with_its_data(tmp_path):
    src = tmp_path / "src"  # a copy: building in the checkout would leave build/ there
    for part in ("pyproject.toml", "README.md", "sim_core", "tools/marsdeploy_tools"):
        copy = shutil.copytree if (ROOT / part).is_dir() else shutil.copy
        (src / part).parent.mkdir(parents=True, exist_ok=True)
        copy(ROOT / part, src / part)
    wheels = tmp_path / "wheels"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(src), "--no-deps", "-q", "-w", str(wheels)],
        check=True,
        cwd=tmp_path,
    )
    (wheel,) = wheels.glob("marsdeploy-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    for data in ("defaults.yaml", "flat_plate_360.csv", "flat_plate_360_gentle.csv"):
        assert f"sim_core/data/{data}" in names
    assert "sim_core/interface/contract.py" in names

    env_dir = tmp_path / "clean"
    venv.create(env_dir, with_pip=True)
    py = env_dir / "bin" / "python"
    subprocess.run([py, "-m", "pip", "install", "-q", "--no-deps", str(wheel)], check=True)
    # the dependencies (numpy, scipy, numba, yaml) from this interpreter's site-packages on
    # PYTHONPATH: a path entry runs no .pth file, so the checkout's editable install stays out
    deps = sysconfig.get_paths()["purelib"]
    out = subprocess.run(
        [py, "-c", _CHECK],
        cwd=tmp_path,
        env={"PYTHONPATH": deps, "HOME": str(Path.home())},
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("ok")
