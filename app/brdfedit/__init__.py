"""brdfedit: edit measured BRDFs through perceptual attributes.

The headless core (``merl``, ``nbrdf``, ``space``, ``functionals``, ``solver``,
``material``) imports neither OpenGL nor a GUI toolkit; ``brdfedit.render`` adds
moderngl and only ``brdfedit.gui`` imports imgui.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__all__ = ["Material", "__version__"]

__version__ = "0.1.0"

if TYPE_CHECKING:
    from .material import Material


def __getattr__(name: str) -> Any:
    # Lazy, so that `import brdfedit` (and the CLI's --help) stays fast.
    if name == "Material":
        from .material import Material

        return Material
    raise AttributeError(f"module 'brdfedit' has no attribute {name!r}")
