# PyInstaller spec: the desktop application and the command line in one folder.
#
#   bash installer/build.sh            (installs PyInstaller, builds, runs the frozen self-test)
#   .venv/bin/pyinstaller --noconfirm --distpath dist --workpath build/pyinstaller installer/sarco-gui.spec
#
# gives dist/sarco_gui/ with two executables, `sarco-gui` (the window; `--self-test` checks the
# bundle) and `sarco` (the command line), sharing one `_internal/` folder: Python, the libraries,
# Qt's plugins, resources/ and the package's data files. One Analysis serves both: the entry
# script (installer/sarco_entry.py) starts the CLI or the window by the executable's name.
# docs/installer.md says what the bundle holds; installer/WINDOWS.md what differs on Windows.
import sys
from importlib import metadata
from pathlib import Path

from PyInstaller.utils.hooks import collect_data_files, collect_submodules, copy_metadata

ROOT = Path(SPECPATH).resolve().parent  # noqa: F821 - SPECPATH is PyInstaller's: installer/
WINDOWS = sys.platform == "win32"

# Every module of the package: much of it is imported inside functions (the scan process, the
# CLI's commands, the calibration procedures), and the two executables reach different parts.
hiddenimports = collect_submodules("sarco_gui")

# Data the package loads at run time: [tool.setuptools.package-data] in pyproject.toml
# (analysis/layers_model.json, py.typed) and resources/ (the icon, the twin's calibration),
# found beside the package as in a source checkout (sarco_gui/gui/main.py,
# sarco_gui/runner/calibration.py look for ROOT/resources).
datas = collect_data_files("sarco_gui", excludes=["**/__pycache__"])
datas += [(str(ROOT / "resources"), "resources")]

# Help ▸ About reads the libraries' versions from their metadata (sarco_gui/support.py).
for dist in ("sarco-gui", "PySide6-Essentials", "shiboken6", "numpy", "scipy", "pyqtgraph",
             "open3d-cpu", "open3d", "pyrealsense2", "pyserial", "pymodbus", "pyigtl",
             "opencv-python-headless", "scikit-image", "av", "Pillow", "plyfile"):
    try:
        metadata.distribution(dist)
    except metadata.PackageNotFoundError:
        continue  # open3d-cpu on Linux x86_64, open3d elsewhere
    datas += copy_metadata(dist)

# Never imported by the application: the test and build tools, and the notebook side of
# open3d's visualisation (its import of dash stays: open3d imports it at start-up).
excludes = ["tkinter", "_tkinter", "pytest", "_pytest", "pytestqt", "hypothesis", "xdist",
            "importlinter", "grimp", "PyInstaller", "sklearn", "circle_fit", "IPython",
            "ipywidgets", "jupyter_core", "nbformat", "jedi", "parso", "prompt_toolkit",
            "matplotlib", "torch", "tensorflow"]

a = Analysis(  # noqa: F821 - PyInstaller's spec names
    [str(ROOT / "installer" / "sarco_entry.py")],
    pathex=[str(ROOT)],
    hiddenimports=hiddenimports,
    datas=datas,
    excludes=excludes,
    noarchive=False,
)
pyz = PYZ(a.pure)  # noqa: F821

icon = str(ROOT / "installer" / "windows" / "sarco_gui.ico") if WINDOWS else None


def executable(name: str, console: bool):
    return EXE(  # noqa: F821
        pyz, a.scripts, [], exclude_binaries=True, name=name, console=console, icon=icon,
        strip=False, upx=False)


exes = [executable("sarco-gui", console=not WINDOWS),  # Windows: no console window behind it
        executable("sarco", console=True)]
if WINDOWS:  # a windowed program has no standard output: the self-test's line needs a console
    exes.append(executable("sarco-gui-console", console=True))
coll = COLLECT(  # noqa: F821
    *exes, a.binaries, a.datas, strip=False, upx=False, name="sarco_gui")
