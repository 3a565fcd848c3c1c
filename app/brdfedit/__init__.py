"""brdfedit: edit measured BRDFs through perceptual attributes.

The headless core (``merl``, ``nbrdf``, ``space``, ``functionals``, ``solver``,
``material``) imports neither OpenGL nor a GUI toolkit; ``brdfedit.render`` adds
moderngl and only ``brdfedit.gui`` imports imgui.
"""

from __future__ import annotations

__all__ = ["__version__"]

__version__ = "0.1.0"
