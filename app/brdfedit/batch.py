"""Run one command over many materials: on all cores, or on a Dask cluster (DESIGN §11).

A batch is a list of per-file tasks, each a plain dict naming the command, its options,
one input and one output path. :func:`run_task` runs one task: the command itself, in
process, as ``brdfedit COMMAND OPTIONS IN -o OUT`` would (commands that print their
result, ``info`` and ``fit``, have their ``--json`` report written to OUT). Every output
is written atomically by the command (:mod:`brdfedit.fileio`), so after a kill an output
either exists whole or not at all, and :func:`plan` skips those that exist: a batch
resumes where it stopped.

Tasks run in this process (one worker), in a process pool (:func:`run_local`), or on
an existing Dask distributed cluster (:func:`run_dask`, the optional ``cluster``
extra). Workers read inputs and write outputs by path, so a cluster's workers need the
same file system (the same paths) as the machine that submits.
"""

from __future__ import annotations

import contextlib
import glob
import io
import json
import logging
import multiprocessing
import os
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import InputError

__all__ = [
    "CLUSTER_EXTRA_MESSAGE",
    "COMMANDS",
    "STDOUT_COMMANDS",
    "Task",
    "default_suffix",
    "default_workers",
    "expand",
    "plan",
    "run_dask",
    "run_local",
    "run_task",
]

log = logging.getLogger(__name__)

#: Commands a batch can run, each once per input.
COMMANDS = ("edit", "gamut", "fit", "export", "render", "info", "convert")
#: Commands whose result is their ``--json`` report on stdout (written to OUT).
STDOUT_COMMANDS = ("info", "fit")
#: Commands that print a ``--json`` report beside writing OUT (kept in the batch report).
_JSON_COMMANDS = ("edit", "gamut", "export")
#: The output suffix of each command (``export`` by its ``--to``).
_SUFFIXES = {
    "edit": ".binary",
    "gamut": ".binary",
    "convert": ".binary",
    "render": ".png",
    "info": ".json",
    "fit": ".json",
}
_EXPORT_SUFFIXES = {"mitsuba": ".xml", "gltf": ".gltf", "mtlx": ".mtlx"}
#: Characters that make an input a glob pattern.
_GLOB = "*?["
#: One line for a missing ``cluster`` extra.
CLUSTER_EXTRA_MESSAGE = (
    "--scheduler needs the optional 'cluster' extra (dask[distributed]), which is not "
    "installed: pip install 'brdfedit[cluster]'"
)
#: ``sys.stdout``/``sys.stderr`` are process-wide: tasks on threads of one process (a
#: threaded Dask worker) take turns.
_CAPTURE_LOCK = threading.Lock()

#: One per-file task: plain data, so that it pickles for a pool or a cluster.
Task = dict[str, Any]


def default_suffix(command: str, options: Sequence[str]) -> str:
    """The output suffix of ``command`` (for ``export``, that of its ``--to``)."""
    if command == "export":
        fmt = None
        for i, item in enumerate(options):
            if item == "--to" and i + 1 < len(options):
                fmt = options[i + 1]
            elif item.startswith("--to="):
                fmt = item.split("=", 1)[1]
        if fmt not in _EXPORT_SUFFIXES:
            raise InputError("batch export: give --to mitsuba|gltf|mtlx (it picks the suffix)")
        return _EXPORT_SUFFIXES[fmt]
    return _SUFFIXES[command]


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def expand(specs: Iterable[str], suffixes: Sequence[str]) -> list[str]:
    """Inputs: a folder gives its material files (recursively, sorted), a glob pattern
    its matches (sorted; ``**`` recurses), a file or a preset name itself. Duplicates
    are dropped.

    Raises
    ------
    InputError
        A pattern that matches nothing, or a folder holding no material file.
    """
    from .collection import expand_inputs

    out: list[str] = []
    seen: set[str] = set()
    for spec in specs:
        if any(c in spec for c in _GLOB) and not os.path.exists(spec):
            matches = sorted(glob.glob(spec, recursive=True))
            if not matches:
                raise InputError(f"{spec}: the pattern matches no file")
            found = [m for m in matches if os.path.isfile(m)]
        elif os.path.isdir(spec):
            found = [str(p) for p, _ in expand_inputs([spec], suffixes)]
            if not found:
                raise InputError(f"{spec}: no {'/'.join(suffixes)} file in this folder")
        else:
            found = [spec]  # a file, or a preset name (the command says if it is neither)
        for item in found:
            key = os.path.abspath(item) if os.path.exists(item) else item
            if key not in seen:
                seen.add(key)
                out.append(item)
    return out


@dataclass(frozen=True)
class Plan:
    """The tasks of a batch: to run, and already done (their output exists)."""

    todo: list[Task]
    done: list[Task]


def plan(
    command: str,
    options: Sequence[str],
    inputs: Sequence[str],
    out_dir: str | os.PathLike[str],
    *,
    suffix: str | None = None,
    force: bool = False,
    prefix: Sequence[str] = (),
) -> Plan:
    """One task per input, writing ``OUT_DIR/<input stem><suffix>``.

    Parameters
    ----------
    command, options
        The command and its options (without IN and ``-o``).
    inputs
        Expanded inputs (:func:`expand`).
    out_dir
        Folder of the outputs.
    suffix
        Output suffix (default: :func:`default_suffix`).
    force
        Redo (and overwrite) outputs that exist; else they count as done.
    prefix
        Global options for every task (``--datasets DIR``, ``--cache DIR``).

    Raises
    ------
    InputError
        Two inputs that would write the same output (one line naming both).
    """
    if command not in COMMANDS:
        raise InputError(f"batch: unknown command {command!r} (choose from {', '.join(COMMANDS)})")
    ext = suffix if suffix is not None else default_suffix(command, options)
    if not ext.startswith("."):
        ext = "." + ext
    folder = Path(out_dir)
    by_output: dict[str, str] = {}
    todo: list[Task] = []
    done: list[Task] = []
    for item in inputs:
        output = str(folder / f"{Path(item).stem}{ext}")
        if output in by_output:
            raise InputError(
                f"{by_output[output]} and {item} would both write {output} "
                "(rename one, or run them as two batches)"
            )
        by_output[output] = item
        task: Task = {
            "command": command,
            "options": list(options),
            "input": item,
            "output": output,
            "force": force,
            "prefix": list(prefix),
        }
        (done if os.path.exists(output) and not force else todo).append(task)
    return Plan(todo=todo, done=done)


@contextlib.contextmanager
def _captured() -> Iterator[tuple[io.StringIO, io.StringIO]]:
    out, err = io.StringIO(), io.StringIO()
    with _CAPTURE_LOCK, contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        yield out, err


def _argv(task: Task) -> list[str]:
    command, options = task["command"], list(task["options"])
    argv = [*task["prefix"], command, *options, task["input"]]
    if command in STDOUT_COMMANDS:
        return argv + ([] if "--json" in options else ["--json"])
    argv += ["-o", task["output"]]
    if task["force"] and "--force" not in options:
        argv.append("--force")
    if command in _JSON_COMMANDS and "--json" not in options:
        argv.append("--json")
    return argv


def run_task(task: Task) -> dict[str, Any]:
    """Run one task; never raises (a failure is the record's ``error``).

    Returns
    -------
    dict
        ``input``, ``output``, ``status`` (``"done"`` or ``"failed"``), ``error`` (the
        command's one line, or None), ``seconds``, and ``result``: the command's JSON
        report where it has one (for ``edit``: targets reached, residual weight, gamut).
    """
    from . import cli, fileio

    t0 = time.perf_counter()
    record: dict[str, Any] = {
        "input": task["input"],
        "output": task["output"],
        "status": "failed",
        "error": None,
        "result": None,
    }
    try:
        with _captured() as (out, err):
            status = cli.main(_argv(task))
        # Ctrl-C or SIGTERM during the task stops the batch, not just this file.
        if status == 130:
            raise KeyboardInterrupt
        if status == 143:
            raise cli.Terminated(15)
        text = out.getvalue()
        if status == 0 and task["command"] in STDOUT_COMMANDS:
            fileio.write_text(task["output"], text, overwrite=bool(task["force"]))
        if status == 0:
            record["status"] = "done"
            with contextlib.suppress(ValueError):
                record["result"] = json.loads(text) if text.strip() else None
        else:
            lines = [ln for ln in err.getvalue().splitlines() if ln.strip()]
            line = lines[-1] if lines else f"exit status {status}"
            record["error"] = line.removeprefix("brdfedit: ").removeprefix("error: ")
    except BaseException as exc:  # one bad file never stops the rest
        if isinstance(exc, KeyboardInterrupt | cli.Terminated | SystemExit):
            raise
        log.warning("batch task %s failed", task["input"], exc_info=True)
        record["error"] = f"{type(exc).__name__}: {exc}"
    record["seconds"] = time.perf_counter() - t0
    return record


def _init_worker(threads: int) -> None:
    """Each pool worker: its share of the cores for BLAS and the block threads."""
    from . import _blas

    _blas.N_THREADS = max(1, threads)
    # A forked child has none of the parent's threads: a block pool made before the fork
    # would take work and never run it.
    _blas._pool.cache_clear()
    with contextlib.suppress(Exception):  # threadpoolctl may find no BLAS to limit
        from threadpoolctl import threadpool_limits

        threadpool_limits(max(1, threads))


def _warm_up() -> None:
    """Load the space and the models once, before workers fork (they share them)."""
    from .errors import BrdfEditError

    try:
        from .hull import load_hull, load_normalisation
        from .space import load_space

        load_space()
        load_hull()
        load_normalisation()
    except BrdfEditError as exc:
        log.info("batch: nothing preloaded (%s); each task says what is missing", exc)


def run_local(
    tasks: Sequence[Task],
    workers: int,
    on_result: Callable[[dict[str, Any]], None],
) -> None:
    """Run tasks here (``workers`` 1) or in a pool of ``workers`` processes.

    On Linux the pool forks after the space and models are loaded, so the workers share
    them; elsewhere (or with other threads running) it spawns fresh interpreters.
    """
    if workers <= 1 or len(tasks) <= 1:
        for task in tasks:
            on_result(run_task(task))
        return
    workers = min(workers, len(tasks))
    methods = multiprocessing.get_all_start_methods()
    # Forking is safe only from a process with no other thread (one could hold a lock).
    forking = "fork" in methods and threading.active_count() == 1
    if forking:
        _warm_up()
        forking = threading.active_count() == 1
    context: Any = multiprocessing.get_context("fork" if forking else "spawn")
    log.info("batch: %d %s workers for %d tasks", workers, context.get_start_method(), len(tasks))
    threads = max(1, default_workers() // workers)
    with ProcessPoolExecutor(workers, context, _init_worker, (threads,)) as pool:
        futures: dict[Future[dict[str, Any]], Task] = {
            pool.submit(run_task, task): task for task in tasks
        }
        try:
            for future in as_completed(futures):
                on_result(_result_of(future, futures[future]))
        except BaseException:
            for future in futures:
                future.cancel()
            raise


def _result_of(future: Any, task: Task) -> dict[str, Any]:
    """A finished future's record; a worker that died gives a failed one."""
    try:
        result: dict[str, Any] = future.result()
        return result
    except Exception as exc:
        log.warning("batch worker for %s failed: %s", task["input"], exc)
        return {
            "input": task["input"],
            "output": task["output"],
            "status": "failed",
            "error": f"worker failed: {type(exc).__name__}: {exc}",
            "result": None,
            "seconds": None,
        }


def run_dask(
    tasks: Sequence[Task],
    address: str,
    on_result: Callable[[dict[str, Any]], None],
    timeout: float = 10.0,
) -> None:
    """Submit the tasks to the Dask distributed scheduler at ``address``.

    Raises
    ------
    InputError
        The ``cluster`` extra is missing, or the scheduler cannot be reached.
    """
    try:
        from dask.distributed import Client
        from dask.distributed import as_completed as dask_completed
    except ImportError:
        raise InputError(CLUSTER_EXTRA_MESSAGE) from None
    try:
        client = Client(address, timeout=timeout)
    except (OSError, TimeoutError, ValueError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"--scheduler {address}: cannot reach the scheduler ({reason})") from None
    try:
        futures = client.map(run_task, list(tasks), pure=False)
        by_key = {f.key: t for f, t in zip(futures, tasks, strict=True)}
        for future in dask_completed(futures):
            on_result(_result_of(future, by_key[future.key]))
    finally:
        client.close()
