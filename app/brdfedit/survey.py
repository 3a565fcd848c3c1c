"""The user study of Serrano et al. (2016): mean opinion scores and training data.

The raw study is ``serrano2016/survey/*.json``: one file per questionnaire (one
crowd worker), holding ten or eleven rated images (numbered entries with ``image`` and
``answers``, each answer a rating 1–5 of the 14 attributes) plus a ``token`` and a
``listID`` entry. Every questionnaire contains the control image
``blue-fabric_5PCs.png`` (at a random position; ten questionnaires contain it twice).

:func:`compute_mos` reproduces the authors' processing (``process_Mturk.m``) and with it
``_final_ans_mtx.mat`` exactly; :func:`training_set` pairs the scores with the stimuli's
coordinates in ``projections_Lab`` (``x = L / 100``), which reproduces ``_final_mtx.mat``;
:func:`cross_validate` measures a training recipe by k-fold cross-validation.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from . import config, fileio
from .constants import N_COMPONENTS
from .errors import DatasetError, InputError
from .functionals import (
    ATTRIBUTES,
    PAPER_RECIPE,
    RBFNetworks,
    check_attributes_file,
    fit_all,
)

__all__ = [
    "CONTROL_ATTRIBUTES",
    "CONTROL_ATTRIBUTES_INTENDED",
    "CONTROL_IMAGE",
    "CONTROL_THRESHOLD",
    "DEFAULT_FOLDS",
    "IQR_LIMIT",
    "MAX_WIDE_ATTRIBUTES",
    "MIN_RATERS",
    "MOS",
    "Model",
    "Questionnaire",
    "TrainingSet",
    "compute_mos",
    "cross_validate",
    "input_file",
    "kfold_splits",
    "load_final_mtx",
    "load_reference_mos",
    "paper_recipe",
    "read_questionnaires",
    "stimulus_inputs",
    "stimulus_key",
    "training_set",
]

#: The control image every questionnaire shows.
CONTROL_IMAGE: str = "blue-fabric_5PCs.png"

#: Attributes of the control image tested by the authors' script. A blue fabric should not
#: look glossy, metallic or sharply reflective; the script tests ``metallic`` twice where
#: the fourth test was evidently meant to be ``refstrng`` (see
#: :data:`CONTROL_ATTRIBUTES_INTENDED`). We keep the quirk: it is what produced the
#: released scores (302 questionnaires kept; the intended test keeps 291).
CONTROL_ATTRIBUTES: tuple[str, ...] = ("glossy", "metallic", "refsharp", "metallic")

#: The control test the authors presumably meant (for comparison only).
CONTROL_ATTRIBUTES_INTENDED: tuple[str, ...] = ("glossy", "metallic", "refsharp", "refstrng")

#: A questionnaire is dropped if its control image got a rating >= this on a tested attribute.
CONTROL_THRESHOLD: int = 4

#: A stimulus rated by fewer questionnaires is dropped.
MIN_RATERS: int = 5
#: Folds of the cross-validation the reports use (the paper reports 10-fold CV).
DEFAULT_FOLDS: int = 10

#: A stimulus whose inter-quartile range is >= IQR_LIMIT on more than MAX_WIDE_ATTRIBUTES
#: attributes is dropped (raters disagreed).
IQR_LIMIT: float = 3.0
MAX_WIDE_ATTRIBUTES: int = 4


@dataclass(frozen=True)
class Questionnaire:
    """One answered questionnaire.

    Attributes
    ----------
    path
        The JSON file.
    token, list_id
        The worker's token and the image list shown.
    images
        Image file names, in the order shown (the control image included).
    ratings
        ``(len(images), 14)`` integer ratings 1–5, columns in :data:`ATTRIBUTES` order.
    """

    path: Path
    token: str
    list_id: str
    images: tuple[str, ...]
    ratings: NDArray[np.int64]

    def passes_control(
        self,
        attributes: Sequence[str] = CONTROL_ATTRIBUTES,
        threshold: int = CONTROL_THRESHOLD,
    ) -> bool:
        """Whether every showing of :data:`CONTROL_IMAGE` got ratings < ``threshold``.

        Parameters
        ----------
        attributes
            The attributes tested (default: the authors' test, with its quirk).
        threshold
            The rating (1–5) that rejects the questionnaire.
        """
        columns = [ATTRIBUTES.index(a) for a in attributes]
        rows = [i for i, image in enumerate(self.images) if image == CONTROL_IMAGE]
        return not bool(np.any(self.ratings[np.ix_(rows, columns)] >= threshold))


@dataclass(frozen=True)
class MOS:
    """Mean opinion scores of the kept stimuli.

    Attributes
    ----------
    names
        Image file names of the kept stimuli, in ``names.txt`` order.
    keys
        The matching keys of ``_final_ans_mtx.mat`` (``i_`` + name without extension,
        with ``-``, ``/`` and spaces removed).
    scores
        ``(n, 14)`` MOS in ``[0, 1]`` (``(mean rating - 1) / 4``), columns in
        :data:`ATTRIBUTES` order.
    n_raters
        ``(n,)`` number of kept questionnaires that rated each stimulus.
    n_questionnaires
        Number of questionnaires read and number kept by the control test.
    dropped
        Stimulus name -> reason, for each stimulus of ``names.txt`` not kept.
    """

    names: tuple[str, ...]
    keys: tuple[str, ...]
    scores: NDArray[np.float64]
    n_raters: NDArray[np.int64]
    n_questionnaires_read: int
    n_questionnaires: int
    dropped: dict[str, str]


@dataclass(frozen=True)
class TrainingSet:
    """Inputs and targets of the functionals.

    Attributes
    ----------
    names
        Stimulus image names.
    x
        ``(n, 5)`` inputs ``L / 100``.
    y
        ``(n, 14)`` targets (MOS in ``[0, 1]``).
    """

    names: tuple[str, ...]
    x: NDArray[np.float64]
    y: NDArray[np.float64]


def _serrano(datasets: str | os.PathLike[str] | None) -> Path:
    return config.serrano_dir(datasets)


def stimulus_key(name: str) -> str:
    """Key of a stimulus in ``_final_ans_mtx.mat``.

    ``"alum-bronze_5PCs.png"`` -> ``"i_alumbronze_5PCs"``: ``i_`` + the name without its
    extension, with ``-``, ``/`` and spaces removed.
    """
    stem = name.rsplit(".", 1)[0] if "." in name else name
    for char in "-/ ":
        stem = stem.replace(char, "")
    return "i_" + stem


def _read_names(serrano: Path) -> tuple[str, ...]:
    path = serrano / "names.txt"
    try:
        names = tuple(line.strip() for line in path.read_text().splitlines() if line.strip())
    except OSError as exc:
        raise DatasetError(f"{path}: cannot read ({exc.strerror})") from None
    if len(set(names)) != len(names):
        raise DatasetError(f"{path}: duplicate stimulus names")
    return names


def _parse_questionnaire(path: Path) -> Questionnaire:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise DatasetError(f"{path}: not a readable JSON questionnaire ({exc})") from None
    if not isinstance(data, dict):
        raise DatasetError(f"{path}: expected a JSON object")
    token, list_id = "", ""
    images: list[str] = []
    rows: list[list[int]] = []
    try:
        for key in sorted(data, key=int):
            entry = data[key]
            if "image" in entry:
                answers = entry["answers"]
                rows.append([int(answers[a]) for a in ATTRIBUTES])
                images.append(str(entry["image"]))
            elif "token" in entry:
                token = str(entry["token"])
            elif "listID" in entry:
                list_id = str(entry["listID"])
    except (KeyError, TypeError, ValueError) as exc:
        raise DatasetError(f"{path}: malformed questionnaire entry ({exc!r})") from None
    ratings = np.array(rows, dtype=np.int64).reshape(-1, len(ATTRIBUTES))
    if np.any((ratings < 1) | (ratings > 5)):
        raise DatasetError(f"{path}: ratings outside 1..5")
    return Questionnaire(path, token, list_id, tuple(images), ratings)


def read_questionnaires(datasets: str | os.PathLike[str] | None = None) -> list[Questionnaire]:
    """All questionnaires of ``serrano2016/survey``, sorted by file name.

    Raises
    ------
    DatasetError
        If the folder is missing or empty, or a file is malformed.
    """
    folder = _serrano(datasets) / "survey"
    paths = sorted(folder.glob("*.json")) if folder.is_dir() else []
    if not paths:
        raise DatasetError(f"{folder}: no questionnaires (*.json) found")
    return [_parse_questionnaire(p) for p in paths]


def _prctile(values: NDArray[np.float64], q: float) -> NDArray[np.float64]:
    # MATLAB's prctile places sample i at percentile 100 (i - 0.5) / n: numpy's "hazen".
    return np.percentile(values, q, axis=0, method="hazen")


def compute_mos(
    datasets: str | os.PathLike[str] | None = None,
    control_attributes: Sequence[str] = CONTROL_ATTRIBUTES,
) -> MOS:
    """Mean opinion scores from the raw questionnaires, as the authors computed them.

    1. Drop a questionnaire whose control image (:data:`CONTROL_IMAGE`, every showing)
       got a rating >= :data:`CONTROL_THRESHOLD` on one of ``control_attributes``.
       The default reproduces the authors' script, which tests ``metallic`` twice and
       never ``refstrng`` (302 of 405 questionnaires kept).
    2. Pool the ratings of each image over the kept questionnaires (the control image's
       ratings included: it is a stimulus like the others).
    3. Drop a stimulus rated fewer than :data:`MIN_RATERS` times, or whose IQR is
       >= :data:`IQR_LIMIT` on more than :data:`MAX_WIDE_ATTRIBUTES` attributes.
    4. Per stimulus and attribute, drop ratings outside ``[Q1 - 1.5 IQR, Q3 + 1.5 IQR]``
       (quartiles as MATLAB's ``prctile``), average the rest and map to ``(mean - 1) / 4``.

    Parameters
    ----------
    datasets
        The datasets folder (default :func:`brdfedit.config.datasets_dir`).
    control_attributes
        Attributes tested on the control image (keys of :data:`ATTRIBUTES`).

    Returns
    -------
    MOS
        Stimuli in ``names.txt`` order.
    """
    unknown = [a for a in control_attributes if a not in ATTRIBUTES]
    if unknown:
        raise InputError(f"unknown control attributes {unknown}")
    serrano = _serrano(datasets)
    check_attributes_file(serrano)
    names = _read_names(serrano)
    questionnaires = read_questionnaires(datasets)
    pooled: dict[str, list[NDArray[np.int64]]] = {}
    kept = 0
    for q in questionnaires:
        if not q.passes_control(control_attributes):
            continue
        kept += 1
        for image, row in zip(q.images, q.ratings, strict=True):
            pooled.setdefault(image, []).append(row)
    out_names: list[str] = []
    scores: list[NDArray[np.float64]] = []
    raters: list[int] = []
    dropped: dict[str, str] = {}
    for name in names:
        rows = pooled.get(name, [])
        if len(rows) < MIN_RATERS:
            dropped[name] = f"rated {len(rows)} times (< {MIN_RATERS})"
            continue
        r = np.array(rows, dtype=np.float64)
        q1, q3 = _prctile(r, 25), _prctile(r, 75)
        iqr = q3 - q1
        n_wide = int(np.count_nonzero(iqr >= IQR_LIMIT))
        if n_wide > MAX_WIDE_ATTRIBUTES:
            dropped[name] = f"IQR >= {IQR_LIMIT:g} on {n_wide} attributes"
            continue
        inside = (r >= q1 - 1.5 * iqr) & (r <= q3 + 1.5 * iqr)
        mean = np.sum(np.where(inside, r, 0.0), axis=0) / np.count_nonzero(inside, axis=0)
        out_names.append(name)
        scores.append((mean - 1.0) / 4.0)
        raters.append(len(rows))
    unnamed = sorted(set(pooled) - set(names))
    if unnamed:
        raise DatasetError(f"{serrano / 'names.txt'}: rated images missing from it: {unnamed[:3]}")
    return MOS(
        names=tuple(out_names),
        keys=tuple(stimulus_key(n) for n in out_names),
        scores=np.array(scores).reshape(-1, len(ATTRIBUTES)),
        n_raters=np.array(raters, dtype=np.int64),
        n_questionnaires_read=len(questionnaires),
        n_questionnaires=kept,
        dropped=dropped,
    )


def _loadmat(path: Path) -> dict[str, object]:
    return fileio.read_mat(path)


def load_reference_mos(
    datasets: str | os.PathLike[str] | None = None,
) -> tuple[tuple[str, ...], NDArray[np.float64]]:
    """The released scores ``_final_ans_mtx.mat``: (keys ``i_...``, values ``(n, 14)``)."""
    path = _serrano(datasets) / "_final_ans_mtx.mat"
    data = _loadmat(path)
    try:
        struct = data["ans_mtx"]
        values = np.asarray(struct["values"][0, 0], dtype=np.float64)  # type: ignore[index]
        keys = tuple(str(n[0][0]) for n in struct["names"][0, 0])  # type: ignore[index]
    except (KeyError, IndexError, ValueError, TypeError) as exc:
        raise DatasetError(
            f"{path}: expected a struct ans_mtx with values and names ({exc})"
        ) from None
    if values.shape != (len(keys), len(ATTRIBUTES)):
        raise DatasetError(f"{path}: values have shape {values.shape}, expected ({len(keys)}, 14)")
    return keys, values


def load_final_mtx(
    datasets: str | os.PathLike[str] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The released training matrix ``_final_mtx.mat``: (x ``(n, 5)`` = L/100, y ``(n, 14)``).

    The file's ``MTX`` is ``(n, 19)``: 14 score columns then the 5 inputs.
    """
    path = _serrano(datasets) / "_final_mtx.mat"
    data = _loadmat(path)
    mtx = np.asarray(data.get("MTX"), dtype=np.float64)
    if mtx.ndim != 2 or mtx.shape[1] != len(ATTRIBUTES) + N_COMPONENTS:
        raise DatasetError(f"{path}: MTX has shape {mtx.shape}, expected (n, 19)")
    return mtx[:, len(ATTRIBUTES) :].copy(), mtx[:, : len(ATTRIBUTES)].copy()


def input_file(name: str, datasets: str | os.PathLike[str] | None = None) -> Path:
    """The ``projections_Lab`` file of a stimulus image.

    Synthesised stimuli ``NNN.png`` map to ``NNN.mat``; MERL materials
    ``name_5PCs.png`` map to ``"name _5PCs.mat"`` (the authors' files have a space).
    """
    stem = name.rsplit(".", 1)[0]
    folder = _serrano(datasets) / "projections_Lab"
    if stem.endswith("_5PCs"):
        stem = stem[: -len("_5PCs")] + " _5PCs"
    return folder / f"{stem}.mat"


def stimulus_inputs(
    names: Sequence[str], datasets: str | os.PathLike[str] | None = None
) -> NDArray[np.float64]:
    """Inputs ``x = L / 100`` ``(len(names), 5)`` of stimulus images (from ``projections_Lab``)."""
    rows = []
    for name in names:
        path = input_file(name, datasets)
        if not path.is_file():
            raise DatasetError(f"{path}: coordinates of stimulus {name} not found")
        lightness = np.asarray(_loadmat(path).get("L"), dtype=np.float64)
        if lightness.size != N_COMPONENTS:
            raise DatasetError(
                f"{path}: L has shape {lightness.shape}, expected (1, {N_COMPONENTS})"
            )
        rows.append(lightness.reshape(N_COMPONENTS) / 100.0)
    return np.array(rows).reshape(-1, N_COMPONENTS)


@lru_cache(maxsize=4)
def _training_set_cached(serrano_parent: Path) -> TrainingSet:
    mos = compute_mos(serrano_parent)
    x = stimulus_inputs(mos.names, serrano_parent)
    for array in (x, mos.scores):
        array.setflags(write=False)
    return TrainingSet(mos.names, x, mos.scores)


def training_set(datasets: str | os.PathLike[str] | None = None) -> TrainingSet:
    """The functionals' training data rebuilt from the raw study (cached per folder, read-only).

    Inputs from :func:`stimulus_inputs`, targets from :func:`compute_mos`; equal to
    ``_final_mtx.mat``.
    """
    return _training_set_cached(_serrano(datasets).parent.resolve())


# -- cross-validation ----------------------------------------------------------------------


class Model(Protocol):
    """Anything with ``evaluate(x (n, 5)) -> (n, m)``, e.g. :class:`RBFNetworks`."""

    def evaluate(self, x: NDArray[np.float64]) -> NDArray[np.float64]: ...


def paper_recipe(x: NDArray[np.float64], y: NDArray[np.float64]) -> RBFNetworks:
    """The paper's recipe (10 k-means centres, sigma = 10, seed 0), for :func:`cross_validate`."""
    return fit_all(x, y, PAPER_RECIPE)


def kfold_splits(
    n: int, k: int = DEFAULT_FOLDS, seed: int = 0
) -> list[tuple[NDArray[np.int64], NDArray[np.int64]]]:
    """(train, test) index pairs of shuffled k-fold CV (:class:`sklearn.model_selection.KFold`)."""
    from sklearn.model_selection import KFold

    if not 2 <= k <= n:
        raise InputError(f"folds must be in 2..{n}, got {k}")
    folds = KFold(n_splits=k, shuffle=True, random_state=seed).split(np.zeros((n, 1)))
    return [(np.asarray(tr, np.int64), np.asarray(te, np.int64)) for tr, te in folds]


def cross_validate(
    k: int = DEFAULT_FOLDS,
    seed: int = 0,
    fit: Callable[[NDArray[np.float64], NDArray[np.float64]], Model] = paper_recipe,
    data: TrainingSet | None = None,
) -> dict[str, float]:
    """Cross-validated MSE of a training recipe, per attribute.

    Every stimulus is predicted once, by the model trained on the other folds; the MSE is
    the mean of these squared errors over all stimuli (pooled, not a mean of fold means).
    The folds depend on ``(n, k, seed)`` only, so recipes compared with the same arguments
    see the same folds.

    Parameters
    ----------
    k, seed
        Number of folds and the shuffling seed.
    fit
        ``fit(x_train (n, 5), y_train (n, 14)) -> model``; default :func:`paper_recipe`.
    data
        Training data; default :func:`training_set`.

    Returns
    -------
    dict
        Attribute key -> MSE (MOS units squared), in :data:`ATTRIBUTES` order.
    """
    data = training_set() if data is None else data
    predictions = np.full(data.y.shape, np.nan)
    for train, test in kfold_splits(len(data.x), k, seed):
        model = fit(data.x[train], data.y[train])
        predictions[test] = model.evaluate(data.x[test])
    mse = np.mean((predictions - data.y) ** 2, axis=0)
    return {a: float(v) for a, v in zip(ATTRIBUTES, mse, strict=True)}
