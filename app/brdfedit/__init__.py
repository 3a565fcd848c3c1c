"""brdfedit: edit measured BRDFs through perceptual attributes.

The headless core (``merl``, ``nbrdf``, ``space``, ``functionals``, ``solver``,
``material``) imports neither OpenGL nor a GUI toolkit; ``brdfedit.render`` adds
moderngl and only ``brdfedit.gui`` imports imgui.
"""

from __future__ import annotations

__all__ = ["Material", "__version__"]

__version__ = "0.1.0"

TYPE_CHECKING = False  # no `typing` import: the CLI starts (and takes Ctrl-C) sooner
if TYPE_CHECKING:
    from .material import Material


def __getattr__(name: str) -> object:
    # Lazy, so that `import brdfedit` (and the CLI's --help) stays fast.
    if name == "Material":
        from .material import Material

        return Material
    raise AttributeError(f"module 'brdfedit' has no attribute {name!r}")
