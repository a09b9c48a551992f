"""The built wheel carries annotations/ and works installed outside the source tree."""

from __future__ import annotations

import shutil
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
IGNORE = shutil.ignore_patterns(".venv", ".git", "demo", "out", "build", "dist", "__pycache__", "*.egg-info",
                                ".pytest_cache", ".ruff_cache", "tests")

CHECK = """
import importlib.resources, os, sys
import m3d2, bsg
from m3d2.annotations import annotations_dir, load_classes, load_scan_splits
assert 'M3D2_ANNOTATIONS' not in os.environ
print(m3d2.__file__)
print(bsg.__file__)
print(annotations_dir())
print(len(load_classes()), load_classes()[0].name, len(load_scan_splits()))
print(importlib.resources.files('bsg.configs').joinpath('det_demo.yaml').is_file())
print(importlib.resources.files('bsg.navigator').joinpath('foxglove_layout.json').is_file())
"""


def test_wheel_installed_in_a_fresh_venv_loads_the_annotations(tmp_path):
    # build from a copy of the sources, so the build leaves nothing in the checkout
    src = tmp_path / "src"
    shutil.copytree(REPO, src, ignore=IGNORE)
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w",
                    str(tmp_path / "dist"), str(src)], check=True, cwd=tmp_path)
    (wheel,) = (tmp_path / "dist").glob("bsg_m3d2-*.whl")
    shutil.rmtree(src)

    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=False)
    python = env_dir / "bin" / "python"
    site = Path(subprocess.run([python, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                               check=True, capture_output=True, text=True).stdout.strip())
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "--no-index", "-q",
                    str(wheel)], check=True, cwd=tmp_path)
    # the dependencies (numpy, torch, ...) come from this interpreter's site-packages, added as a plain path: a
    # path line of a .pth file is not a site dir, so the editable install's finder there is not run, and the
    # installed wheel (earlier on sys.path) is what `import m3d2` finds
    (site / "deps.pth").write_text(sysconfig.get_path("purelib") + "\n")
    out = subprocess.run([python, "-c", CHECK], check=True, capture_output=True, text=True, cwd=tmp_path,
                         env={"PATH": "/usr/bin:/bin"}).stdout.splitlines()
    m3d2_file, bsg_file, folder, counts, configs, layout = out
    assert Path(m3d2_file).is_relative_to(site) and Path(bsg_file).is_relative_to(site)
    assert Path(folder) == site / "m3d2" / "_annotations"
    assert counts == "17 chair 90" and configs == "True"
    assert layout == "True"  # the Foxglove layout of navigate --record
    assert (env_dir / "bin" / "m3d2").is_file()  # console scripts installed
