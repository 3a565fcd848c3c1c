"""``brdfedit batch COMMAND [OPTIONS] IN… -o DIR``: one command over many materials.

Inputs are files, folders (searched for ``.binary``, ``.h5`` and ``.hdf5``), glob
patterns and preset names. Each input gives one output ``DIR/<stem><suffix>`` written
atomically by the command; outputs already there are skipped, so a run that was
stopped resumes. ``--workers N`` runs N processes on this machine (default: all
cores); ``--scheduler ADDRESS`` submits the same per-file tasks to a running Dask
distributed scheduler (the optional ``cluster`` extra), whose workers must see the
same paths (a shared file system). A JSON report (``DIR/batch-report.json``) has one
line per file; one bad file never stops the others, and the exit status is 1 when any
failed. See :mod:`brdfedit.batch`.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

from ..errors import InputError
from ._common import add_command

__all__ = ["REPORT_NAME", "register", "run", "split_arguments"]

#: The report's name in the output folder (unless ``--report`` names another file).
REPORT_NAME = "batch-report.json"
#: Seconds between rewrites of the report while a batch runs.
_REPORT_EVERY = 5.0

_EPILOG = """examples:
  brdfedit batch edit --set glossy=+0.1 --hold bright scene/*.binary -o edited/
  brdfedit batch gamut --keep all rgl/ -o in-gamut/ --workers 8
  brdfedit batch info 'db/**/*.h5' -o info/ --scheduler tcp://10.0.0.5:8786
  brdfedit batch export --to gltf mats/ -o gltf/

Workers on a Dask cluster read inputs and write outputs by path: they need the same
file system (the same paths) as this machine."""

#: batch's own options: (flags, takes a value).
_OWN = {
    "-o": True,
    "--output": True,
    "--workers": True,
    "--scheduler": True,
    "--suffix": True,
    "--report": True,
    "--redo": False,
    "--quiet": False,
}


def register(subparsers: Any) -> None:
    """Add the ``batch`` subcommand to the CLI's subparsers."""
    from ..batch import COMMANDS

    parser = add_command(
        subparsers,
        "batch",
        run,
        help="run edit, gamut, fit, export, render, info or convert over many files",
        description=(
            "Run one command over many materials (files, folders, glob patterns, preset "
            "names), one output per input in DIR, on all cores or on a Dask cluster. "
            "Outputs already in DIR are skipped, so a stopped run resumes; DIR/"
            f"{REPORT_NAME} reports every file."
        ),
    )
    parser.epilog = _EPILOG
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument(
        "batch_command", choices=COMMANDS, metavar="COMMAND", help="|".join(COMMANDS)
    )
    parser.add_argument(
        "rest",
        nargs=argparse.REMAINDER,
        metavar="[OPTIONS] IN… -o DIR",
        help="the command's options, the inputs, and batch's own: -o/--output DIR, "
        "--workers N (default: all cores), --scheduler ADDRESS (Dask), --suffix EXT, "
        "--report FILE, --redo (run again and overwrite outputs that exist), --quiet",
    )


def _sub_parser(command: str) -> argparse.ArgumentParser:
    from ..cli import build_parser

    parser = build_parser()
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            sub: argparse.ArgumentParser = action.choices[command]
            return sub
    raise AssertionError("the command line has no subcommands")  # pragma: no cover


def split_arguments(command: str, rest: list[str]) -> tuple[dict[str, Any], list[str], list[str]]:
    """Split ``rest`` into batch's own options, the command's options and the inputs.

    An option is the command's when its parser knows it; it takes the next item as its
    value unless it is a flag.

    Raises
    ------
    InputError
        An option neither batch nor the command knows, or one missing its value.
    """
    sub = _sub_parser(command)
    own: dict[str, Any] = {}
    options: list[str] = []
    inputs: list[str] = []
    items = list(rest)
    i = 0
    while i < len(items):
        item = items[i]
        name, eq, value = item.partition("=")
        if item == "--":
            inputs.extend(items[i + 1 :])
            break
        if name in _OWN:
            if _OWN[name]:
                if not eq:
                    if i + 1 >= len(items):
                        raise InputError(f"batch: {name} needs a value")
                    i += 1
                    value = items[i]
                own["output" if name == "-o" else name.lstrip("-")] = value
            else:
                own[name.lstrip("-")] = True
        elif item.startswith("-") and len(item) > 1 and not item[1].isdigit():
            action = sub._option_string_actions.get(name)
            if action is None:
                raise InputError(
                    f"batch {command}: unknown option {name} (see brdfedit {command} -h)"
                )
            if action.option_strings[0] in ("-o", "--output"):
                raise InputError(f"batch {command}: -o names the output folder of the batch")
            options.append(item)
            if action.nargs != 0 and not eq:
                if i + 1 >= len(items):
                    raise InputError(f"batch {command}: {name} needs a value")
                i += 1
                options.append(items[i])
        else:
            inputs.append(item)
        i += 1
    return own, options, inputs


def _check_options(command: str, options: list[str]) -> None:
    """Let the command's own parser judge its options (a bad one fails before any work)."""
    from ..batch import STDOUT_COMMANDS

    sub = _sub_parser(command)
    probe = [*options, "IN"] if command in STDOUT_COMMANDS else [*options, "IN", "-o", "OUT"]
    sub.parse_args(probe)  # exits 2 with the parser's one line on a bad option


def _output_folder(text: str) -> Path:
    from .. import fileio

    folder = Path(text)
    if folder.exists() and not folder.is_dir():
        raise InputError(f"-o {text}: the batch's output must be a folder, found a file")
    missing = fileio.missing_folders(folder, "-o")
    fileio.create_folders(missing, "-o")
    fileio.check_folder_writable(folder / "x", "-o", named=text)
    return folder


def _within(path: str, folder: Path) -> bool:
    try:
        return Path(os.path.abspath(path)).is_relative_to(folder.absolute())
    except ValueError:
        return False


def run(args: argparse.Namespace) -> int:
    """Run ``brdfedit batch``; returns 0, or 1 when any file failed."""
    from tqdm import tqdm

    from .. import batch, fileio, strictjson
    from ..collection import MATERIAL_SUFFIXES

    command = args.batch_command
    own, options, specs = split_arguments(command, list(args.rest))
    if "--force" in options:  # the command's own overwrite flag: batch's --redo
        options = [o for o in options if o != "--force"]
        own["redo"] = True
    if "output" not in own:
        raise InputError(f"batch {command}: give the output folder with -o DIR")
    if not specs:
        raise InputError(f"batch {command}: give the inputs (files, folders, patterns, presets)")
    if "workers" in own and "scheduler" in own:
        raise InputError("batch: --workers and --scheduler exclude each other")
    workers = batch.default_workers()
    if "workers" in own:
        text = str(own["workers"])
        if not text.isdigit() or int(text) < 1:
            raise InputError(f"--workers {text}: expected a whole number >= 1")
        workers = int(text)
    _check_options(command, options)
    folder = Path(str(own["output"]))
    if folder.exists() and not folder.is_dir():
        raise InputError(f"-o {folder}: the batch's output must be a folder, found a file")
    inputs = [s for s in batch.expand(specs, MATERIAL_SUFFIXES) if not _within(s, folder)]
    if not inputs:
        raise InputError(f"batch {command}: no inputs left (all lie in the output folder)")
    prefix: list[str] = []
    for flag, value in (("--datasets", args.datasets), ("--cache", args.cache)):
        if value:
            prefix += [flag, os.path.abspath(value)]
    the_plan = batch.plan(
        command,
        options,
        inputs,
        folder,
        suffix=own.get("suffix"),
        force=bool(own.get("redo")),
        prefix=prefix,
    )
    _output_folder(str(folder))  # made only now: a refused batch leaves nothing behind
    report_path = Path(own["report"]) if "report" in own else folder / REPORT_NAME
    records: dict[str, dict[str, Any]] = {}
    for task in the_plan.done:
        records[task["input"]] = {
            "input": task["input"],
            "output": task["output"],
            "status": "skipped",
            "error": None,
            "result": None,
            "seconds": 0.0,
            "note": "output exists (done before); --redo runs it again",
        }
    where = own.get("scheduler") or f"{workers} worker{'s' * (workers > 1)}"
    started = time.perf_counter()
    last_write = [started]

    def write_report() -> None:
        ordered = [records[i] for i in inputs if i in records]
        counts = {s: sum(r["status"] == s for r in ordered) for s in ("done", "skipped", "failed")}
        payload = {
            "command": command,
            "options": options,
            "output_folder": str(folder),
            "where": where,
            "inputs": len(inputs),
            "finished": len(ordered) == len(inputs),
            "seconds": time.perf_counter() - started,
            **counts,
            "files": ordered,
        }
        fileio.write_text(report_path, strictjson.dumps(payload, indent=1) + "\n")
        last_write[0] = time.perf_counter()

    show = not own.get("quiet") and sys.stderr.isatty()
    # No monitor thread: the pool forks only from a process without other threads.
    tqdm.monitor_interval = 0
    with tqdm(
        total=len(the_plan.todo),
        desc=f"batch {command}",
        unit="file",
        file=sys.stderr,
        disable=not show,
    ) as bar:

        def on_result(record: dict[str, Any]) -> None:
            records[record["input"]] = record
            bar.update(1)
            if record["status"] == "failed":
                bar.write(f"failed {record['input']}: {record['error']}", file=sys.stderr)
            if time.perf_counter() - last_write[0] >= _REPORT_EVERY:
                write_report()

        try:
            if "scheduler" in own:
                batch.run_dask(the_plan.todo, str(own["scheduler"]), on_result)
            else:
                batch.run_local(the_plan.todo, workers, on_result)
        finally:
            write_report()  # also after Ctrl-C: what finished is reported
    failed = [r for r in records.values() if r["status"] == "failed"]
    done = sum(r["status"] == "done" for r in records.values())
    print(
        f"{report_path}: {done} done, {len(the_plan.done)} skipped (done before), "
        f"{len(failed)} failed, of {len(inputs)} ({where}, "
        f"{time.perf_counter() - started:.1f} s)"
    )
    return 1 if failed else 0
