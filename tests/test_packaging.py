"""The wheel a user installs with pip: built from a copy of the source, installed into a clean virtual
environment (the dependencies come from the development environment), and run on a command that needs the
shipped class maps, so a file missing from the package data fails here and not on a user's machine."""

import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_wheel_carries_its_shipped_files(tmp_path, data_dir):
    source = tmp_path / "source"  # building in a copy leaves no build/ folder in the checkout
    shutil.copytree(ROOT / "src", source / "src", ignore=shutil.ignore_patterns("*.egg-info", "__pycache__"))
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, source)
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation",
                    "--wheel-dir", str(tmp_path / "dist"), str(source)], check=True)
    wheel = next((tmp_path / "dist").glob("egotrav-*.whl"))

    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    site = Path(subprocess.run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())
    # The dependencies from this environment, after the wheel's own files (a .pth line adds a path; the
    # editable install's finder there is not loaded, since .pth files inside an added path are not read).
    (site / "dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "--quiet", "--no-deps",
                    str(wheel)], check=True)

    where = subprocess.run([python, "-c", "import egotrav; print(egotrav.__file__)"], capture_output=True,
                           text=True, check=True).stdout.strip()
    assert Path(where).is_relative_to(site), where  # the installed wheel, not the checkout
    result = subprocess.run([venv / "bin" / "egotrav", "labels", "convert", data_dir / "camvid", tmp_path / "out",
                             "--classes", "camvid"], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert len(list((tmp_path / "out" / "labels").glob("*.png"))) == 5
    listed = subprocess.run([python, "-c", "from importlib.resources import files; r = files('egotrav');"
                             "print(sorted(str(p.relative_to(r)) for p in r.rglob('*.yaml')))"],
                            capture_output=True, text=True, check=True).stdout
    for shipped in ("configs/urban.yaml", "configs/classmaps/mapillary.yaml", "configs/heuristics/ade20k.yaml",
                    "configs/labelmaps/camvid.yaml"):
        assert shipped in listed, listed
    assert (Path(where).parent / "review" / "static").is_dir()
