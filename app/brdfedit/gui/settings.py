"""Preferences, recent files and crash-recovery autosave of the editor.

Preferences (view options, recent files, the docking layout's ``.ini``) live in the
user config folder (platformdirs, overridable with ``BRDFEDIT_CONFIG``); the autosave
of the edit history lives in the user data folder (``BRDFEDIT_DATA``). Every file is
written atomically (temporary file + rename) so a crash never leaves half a file.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import platformdirs

from .. import fileio

__all__ = [
    "MAX_RECENT",
    "Autosave",
    "Settings",
    "autosave_path",
    "clear_autosave",
    "config_dir",
    "data_dir",
    "layout_ini_path",
    "load_autosave",
    "write_autosave",
]

#: Number of recent files remembered.
MAX_RECENT = 10


def config_dir() -> Path:
    """The folder of the preferences (created if missing)."""
    override = os.environ.get("BRDFEDIT_CONFIG")
    path = Path(override) if override else Path(platformdirs.user_config_dir("brdfedit", False))
    path.mkdir(parents=True, exist_ok=True)
    return path


def data_dir() -> Path:
    """The folder of the autosave (created if missing)."""
    override = os.environ.get("BRDFEDIT_DATA")
    path = Path(override) if override else Path(platformdirs.user_data_dir("brdfedit", False))
    path.mkdir(parents=True, exist_ok=True)
    return path


def layout_ini_path() -> Path:
    """Where hello_imgui keeps the docking layout and window geometry."""
    return config_dir() / "layout.ini"


def _atomic_write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fileio.write_text(path, text)


@dataclass
class Settings:
    """User preferences remembered between runs.

    Attributes
    ----------
    recent
        Most recent first: file paths or preset names.
    mesh
        ``"sphere"``, ``"teapot"`` or a mesh file path.
    environment
        A procedural environment name or an image path.
    env_rotation
        Environment rotation about the vertical axis, degrees.
    exposure
        Exposure in EV stops.
    tonemap
        ``"filmic"`` or ``"linear"``.
    show_background
        Whether the environment is drawn behind the object.
    attribute
        Attribute shown in the space view.
    pair
        The two components of the space view (0-based).
    """

    recent: list[str] = field(default_factory=list)
    mesh: str = "sphere"
    environment: str = "studio"
    env_rotation: float = 0.0
    exposure: float = 0.0
    tonemap: str = "filmic"
    show_background: bool = True
    attribute: str = "metallic"
    pair: tuple[int, int] = (0, 1)

    @classmethod
    def path(cls) -> Path:
        """The preferences file."""
        return config_dir() / "settings.json"

    @classmethod
    def load(cls) -> Settings:
        """Read the preferences; unknown or malformed entries fall back to defaults."""
        try:
            raw = json.loads(cls.path().read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return cls()
        if not isinstance(raw, dict):
            return cls()
        settings = cls()
        for f in fields(cls):
            if f.name not in raw:
                continue
            value = raw[f.name]
            default = getattr(settings, f.name)
            try:
                if isinstance(default, tuple):
                    value = tuple(int(v) for v in value)
                    if (
                        len(value) != 2
                        or value[0] == value[1]
                        or not all(0 <= v < 5 for v in value)
                    ):
                        continue
                elif isinstance(default, list):
                    value = [str(v) for v in value][:MAX_RECENT]
                elif isinstance(default, bool):
                    value = bool(value)
                elif isinstance(default, float):
                    value = float(value)
                else:
                    value = str(value)
            except (TypeError, ValueError):
                continue
            setattr(settings, f.name, value)
        return settings

    def save(self) -> None:
        """Write the preferences."""
        _atomic_write(self.path(), json.dumps(asdict(self), indent=2))

    def add_recent(self, item: str) -> None:
        """Put ``item`` first in the recent list (no duplicates, at most :data:`MAX_RECENT`)."""
        self.recent = [item, *[r for r in self.recent if r != item]][:MAX_RECENT]


@dataclass
class Autosave:
    """The edit history of the open material, enough to rebuild it after a crash.

    Attributes
    ----------
    source
        The file path or preset name the material was opened from.
    history
        The material's history as plain data (``Material.history_dict()``).
    saved_path
        Where the material was last saved, if anywhere.
    """

    source: str
    history: dict[str, Any]
    saved_path: str | None = None

    @property
    def n_states(self) -> int:
        """Number of history states."""
        entries = self.history.get("entries", [])
        return len(entries) if isinstance(entries, list) else 0


def autosave_path() -> Path:
    """The autosave file."""
    return data_dir() / "autosave.json"


def write_autosave(record: Autosave) -> None:
    """Write the autosave (atomically)."""
    _atomic_write(autosave_path(), json.dumps(asdict(record)))


def load_autosave() -> Autosave | None:
    """The autosave left by a session that did not exit cleanly, if any."""
    try:
        raw = json.loads(autosave_path().read_text(encoding="utf-8"))
        record = Autosave(
            source=str(raw["source"]),
            history=dict(raw["history"]),
            saved_path=raw.get("saved_path"),
        )
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if record.n_states < 1:
        return None
    return record


def clear_autosave() -> None:
    """Remove the autosave (on a clean exit)."""
    autosave_path().unlink(missing_ok=True)
