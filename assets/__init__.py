"""The project's own assets (teapot patches, icon), shipped as package data (``brdfedit.assets``)."""
