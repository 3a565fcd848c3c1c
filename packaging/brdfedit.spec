# PyInstaller spec of the standalone brdfedit app (one folder: dist/brdfedit/).
#
# Run through packaging/build.sh, which installs the built wheel into
# build/pyinstaller/pkg and points BRDFEDIT_PKG_DIR at it, so the app is made from
# exactly what the wheel ships (brdfedit.shaders and brdfedit.assets included).
#
# Linux: tested here (packaging/smoke.sh). macOS and Windows: the branches below make
# an .app bundle (BUNDLE, icon.icns) and a windowed .exe with icon.ico; they are
# UNTESTED — no such machine was available. The data sets are not bundled: the app
# looks in $BRDFEDIT_DATASETS, then the user data folder (see README).
# ruff: noqa
import os
import sys
from pathlib import Path

from PyInstaller.utils.hooks import collect_data_files, collect_dynamic_libs, collect_submodules

HERE = Path(SPECPATH)
ROOT = HERE.parent
PKG = os.environ.get("BRDFEDIT_PKG_DIR", str(ROOT / "build" / "pyinstaller" / "pkg"))
ICON_PNG = ROOT / "assets" / "icon.png"

datas = []
binaries = []
hiddenimports = []

# Our own package: every module (the CLI imports its commands by name), the package
# data (shaders, assets) at brdfedit/shaders and brdfedit/assets, and the .py sources,
# which the cache keys hash (space.space_cache_key, hull._cache_key): with them the app
# computes the same keys as an installed copy and can share its cache.
hiddenimports += collect_submodules("brdfedit")
datas += collect_data_files("brdfedit", include_py_files=True)

# imgui-bundle: its assets (fonts, icons) and the GLFW library it ships, but not the
# demos. The glfw Python package loads that library (PYGLFW_LIBRARY, set by imgui_bundle)
# or its own copy, which is bundled too.
datas += collect_data_files(
    "imgui_bundle", excludes=["demos_python/**", "demos_cpp/**", "demos_assets/**", "**/*.pyi"]
)
binaries += collect_dynamic_libs("imgui_bundle")
binaries += collect_dynamic_libs("glfw")
hiddenimports += collect_submodules("imgui_bundle", filter=lambda n: ".demos" not in n)
hiddenimports += ["glfw"]

# moderngl picks its GL loader (EGL for headless rendering, GLX in a window) at run
# time; the system's GL drivers (Mesa, vendor) are used, never bundled.
hiddenimports += collect_submodules("glcontext") + ["moderngl"]
datas += collect_data_files("trimesh")

# Heavy optional packages the app does not import. colour-science is not one: the
# albedo's CIELab (the colour panel, a*/b* edits) needs it.
excludes = ["tkinter", "matplotlib", "mitsuba", "drjit", "IPython", "pytest"]

a = Analysis(
    [str(HERE / "brdfedit_main.py")],
    pathex=[PKG],
    binaries=binaries,
    datas=datas,
    hiddenimports=hiddenimports,
    excludes=excludes,
    noarchive=False,
)
pyz = PYZ(a.pure)

if sys.platform == "win32":  # UNTESTED
    icon = str(ROOT / "build" / "icon.ico")  # written by build.sh with make_icon.py --ico
elif sys.platform == "darwin":  # UNTESTED
    icon = str(ROOT / "build" / "icon.icns")
else:
    icon = None  # Linux executables carry no icon; desktop files point at icon.png

exe = EXE(
    pyz,
    a.scripts,
    [],
    exclude_binaries=True,
    name="brdfedit",
    console=True,  # a command-line tool first; `brdfedit gui` opens the window
    icon=icon,
    upx=False,
)
coll = COLLECT(exe, a.binaries, a.datas, name="brdfedit", upx=False)

if sys.platform == "darwin":  # UNTESTED: a double-clickable app bundle around the folder
    app = BUNDLE(
        coll,
        name="brdfedit.app",
        icon=icon,
        bundle_identifier="org.brdfedit.brdfedit",
        info_plist={"NSHighResolutionCapable": True, "CFBundleShortVersionString": "0.1.0"},
    )
