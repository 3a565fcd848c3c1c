"""Writing a material's export to disk, for the editor's Export menu and ``--table``.

:func:`write_export` fits a table (:func:`brdfedit.fit.fit`), renders the chosen format
with :mod:`brdfedit.export`, and writes every file atomically as a set: all files go
to temporary names in their folders first and are renamed into place only when all
were written, so a failure leaves no partial output. Existing files are replaced only
with ``overwrite``.

With ``with_table`` (Mitsuba only) the scene renders the table itself through the
``merl`` BSDF plugin (:mod:`brdfedit.mitsuba`): the MERL file is written beside the
scene (:func:`table_path_for`) and named by a relative path, and the fit supplies the
plugin's sampling lobe (:func:`brdfedit.merl_bsdf.lobe_from_fit`).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from . import export, fileio, merl
from .consumer_fit import ConsumerFit, consumer_fit
from .errors import InputError
from .fit import FitResult
from .merl_bsdf import SamplingLobe, lobe_from_fit, table_scene_xml

__all__ = [
    "SUFFIXES",
    "ExportWritten",
    "check_output",
    "content",
    "sampling_lobe",
    "table_path_for",
    "write_export",
]

#: Output suffixes each format accepts.
SUFFIXES: dict[str, tuple[str, ...]] = {
    "mitsuba": (".xml",),
    "gltf": (".glb", ".gltf"),
    "mtlx": (".mtlx",),
}
_TABLE_SUFFIX = ".binary"


@dataclass(frozen=True)
class ExportWritten:
    """What :func:`write_export` wrote.

    Attributes
    ----------
    fit
        The fit the export was made from: the format's own model
        (:func:`brdfedit.consumer_fit.consumer_fit`).
    paths
        The files written (the scene or document first; the table second, unless it
        was already in place).
    """

    fit: ConsumerFit
    paths: tuple[Path, ...]


def table_path_for(out: str | os.PathLike[str]) -> Path:
    """The MERL file written beside a table scene: the scene's name with ``.binary``."""
    return Path(out).with_suffix(_TABLE_SUFFIX)


def sampling_lobe(result: FitResult | ConsumerFit) -> SamplingLobe:
    """The ``merl`` plugin's sampling lobe for a table scene, from a fit of the table."""
    if isinstance(result, ConsumerFit):
        return SamplingLobe(result.distribution, result.alpha, result.specular_probability())
    return lobe_from_fit(result)


def content(
    fmt: str,
    result: FitResult | ConsumerFit,
    out: str | os.PathLike[str],
    table_filename: str | None = None,
) -> bytes:
    """The bytes of one export of ``result`` to ``out``.

    Parameters
    ----------
    fmt
        ``mitsuba``, ``gltf`` or ``mtlx``.
    result
        The fit.
    out
        Destination (its suffix picks ``.glb`` or ``.gltf``).
    table_filename
        Mitsuba only: render this MERL file (as the scene names it) through the ``merl``
        plugin instead of the fitted BSDF.
    """
    if fmt == "mitsuba":
        scene = export.mitsuba_scene_xml(result)
        if table_filename is not None:
            scene = table_scene_xml(scene, table_filename, sampling_lobe(result))
        return scene.encode("utf-8")
    if table_filename is not None:
        raise InputError(f"only Mitsuba scenes can render the table itself, not {fmt}")
    if fmt == "gltf":
        return export.gltf_bytes(result, binary=Path(out).suffix.lower() == ".glb")
    if fmt == "mtlx":
        return export.mtlx_document(result).encode("utf-8")
    raise InputError(f"export format must be one of {', '.join(SUFFIXES)}, found {fmt!r}")


def _check(path: Path, overwrite: bool, inputs: Sequence[str | os.PathLike[str]] = ()) -> None:
    fileio.check_target(path, overwrite, inputs, option="-o")


def check_output(
    out: str | os.PathLike[str],
    fmt: str,
    overwrite: bool = False,
    *,
    with_table: bool = False,
    inputs: Sequence[str | os.PathLike[str]] = (),
) -> Path:
    """Check that an export of format ``fmt`` may be written to ``out``; return its path.

    Cheap (no fit): callers check before the work, :func:`write_export` checks again.

    Raises
    ------
    InputError
        For an unknown format, a suffix that does not suit it, ``with_table`` on a
        format other than Mitsuba, or a target :func:`brdfedit.fileio.check_target`
        refuses (a missing folder, an existing file without ``overwrite``, an input).
    """
    path = Path(out)
    if fmt not in SUFFIXES:
        raise InputError(f"export format must be one of {', '.join(SUFFIXES)}, found {fmt!r}")
    if path.suffix.lower() not in SUFFIXES[fmt]:
        raise InputError(f"{path}: a {fmt} export writes {' or '.join(SUFFIXES[fmt])} files")
    if with_table and fmt != "mitsuba":
        raise InputError(f"{path}: only Mitsuba scenes can render the table itself")
    _check(path, overwrite, inputs)
    return path


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.exists() and b.exists() and a.samefile(b)
    except OSError:
        return False


def _payload_writer(path: Path, payload: bytes | merl.MerlBRDF) -> Callable[[Path], None]:
    if isinstance(payload, merl.MerlBRDF):
        return merl.writer(path, payload)  # written straight into the set's temporary

    def write(tmp: Path) -> None:
        tmp.write_bytes(payload)

    return write


def _write_all(
    data: list[tuple[Path, bytes | merl.MerlBRDF]],
    overwrite: bool,
    inputs: Sequence[str | os.PathLike[str]] = (),
) -> None:
    """Write every file atomically as a set (all temporaries first, then the renames)."""
    items = [(path, _payload_writer(path, p)) for path, p in data]
    fileio.write_files(items, overwrite=overwrite, inputs=inputs)


def write_export(
    table: merl.MerlBRDF,
    out: str | os.PathLike[str],
    fmt: str,
    model: str = "ggx",
    *,
    with_table: bool = False,
    overwrite: bool = False,
    source: str = "",
    table_file: str | os.PathLike[str] | None = None,
    result: FitResult | None = None,
    inputs: Sequence[str | os.PathLike[str]] = (),
) -> ExportWritten:
    """Fit ``table`` and write its export to ``out`` (and the table beside it).

    Parameters
    ----------
    table
        The material.
    out
        The scene or document to write; its suffix must suit ``fmt`` (see
        :data:`SUFFIXES`).
    fmt
        ``mitsuba``, ``gltf`` or ``mtlx``.
    model
        ``ggx`` or ``beckmann``.
    with_table
        Mitsuba only: the scene renders ``table`` through the ``merl`` plugin; the table
        is written to :func:`table_path_for` ``(out)``.
    overwrite
        Replace existing files.
    source
        Name of the material, recorded in the fit (and the scene's comment).
    result
        Parameters to export instead of fitting ``table`` (e.g. an analytic edit of its
        fit); with ``with_table`` they only steer the plugin's sampling.
    table_file
        A MERL file that already holds ``table`` (the file it was read from); when it
        is the file beside ``out`` the scene names it and it is not rewritten.
    inputs
        Files the calling command reads (e.g. its input table): none may be overwritten.

    Raises
    ------
    InputError
        For a wrong suffix or format, an existing file without ``overwrite``, a missing
        folder, or a write that fails (nothing is left behind then).
    """
    path = check_output(out, fmt, overwrite, with_table=with_table, inputs=inputs)
    files: list[tuple[Path, bytes | merl.MerlBRDF]] = []
    table_name = None
    rewrite_table = with_table
    if with_table:
        table_path = table_path_for(path)
        table_name = table_path.name
        if table_file is not None and _same_file(table_path, Path(table_file)):
            rewrite_table = False
        else:
            _check(table_path, overwrite)
    # The format's own model fitted to the table, or to the given parameters' table (an
    # analytic edit is a Lambert + Cook–Torrance model: its tabulation is what it means).
    fitted = consumer_fit(
        table if result is None else result.table(),
        fmt,
        model,
        source=source or (result.source if result is not None else ""),
    )
    files.append((path, content(fmt, fitted, path, table_name)))
    if rewrite_table:
        files.append((table_path, table))
    _write_all(files, overwrite, inputs)
    return ExportWritten(fit=fitted, paths=tuple(p for p, _ in files))
