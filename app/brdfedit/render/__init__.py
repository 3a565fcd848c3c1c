"""Rendering of tabulated BRDFs with moderngl (headless EGL or inside the editor).

Modules: :mod:`.context` (the one place creating GL contexts), :mod:`.texture` (the
BRDF table on the GPU), :mod:`.meshes`, :mod:`.environments`, :mod:`.camera`,
:mod:`.tonemap` and :mod:`.renderer` (the progressive renderer; its docstring
documents the API). Importing this package does not create a context.
"""

from __future__ import annotations

from .camera import Camera
from .context import (
    GLUnavailableError,
    attach_current_context,
    create_headless_context,
    is_software_renderer,
)
from .environments import Environment, environment_from_spec, load_environment
from .meshes import Mesh, load_mesh, mesh_from_spec, teapot, uv_sphere
from .renderer import (
    DirectionalLight,
    Renderer,
    StillResult,
    lambertian_table,
    render_still,
)
from .texture import prepare_table

__all__ = [
    "Camera",
    "DirectionalLight",
    "Environment",
    "GLUnavailableError",
    "Mesh",
    "Renderer",
    "StillResult",
    "attach_current_context",
    "create_headless_context",
    "environment_from_spec",
    "is_software_renderer",
    "lambertian_table",
    "load_environment",
    "load_mesh",
    "mesh_from_spec",
    "prepare_table",
    "render_still",
    "teapot",
    "uv_sphere",
]
