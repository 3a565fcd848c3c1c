"""GLSL sources of the renderer, shipped as package data (``brdfedit.shaders``)."""
