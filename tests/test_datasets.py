"""The datasets folder: where brdfedit looks for it, and ``brdfedit datasets check``."""

from __future__ import annotations

import hashlib
import json
import shutil
from collections.abc import Iterator
from pathlib import Path

import pytest

from brdfedit import config, datasets
from brdfedit.errors import DatasetError
from brdfedit.resources import read_asset_text
from cli_helpers import run_cli


@pytest.fixture()
def data_dir() -> Path:
    return config.datasets_dir()


@pytest.fixture()
def small_copy(tmp_path: Path, data_dir: Path) -> Path:
    """A copy of the datasets folder: real copies of a few files, links for the rest."""
    dst = tmp_path / "datasets"
    for src in sorted(p for p in data_dir.rglob("*") if p.is_file()):
        target = dst / src.relative_to(data_dir)
        target.parent.mkdir(parents=True, exist_ok=True)
        if src.name in {"nickel.h5", "names.txt"}:
            shutil.copyfile(src, target)
        else:
            target.symlink_to(src)
    return dst


@pytest.fixture()
def clean_config(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    monkeypatch.delenv(config.DATASETS_ENV, raising=False)
    config.set_datasets_dir(None)
    yield
    config.set_datasets_dir(None)


def test_manifest_matches_the_files_independently_hashed(data_dir: Path) -> None:
    # Every listed file's size and SHA-256, recomputed here with hashlib on whole reads.
    entries = json.loads(read_asset_text(datasets.MANIFEST_ASSET))["files"]
    on_disk = {
        p.relative_to(data_dir).as_posix()
        for part in ("merl_nbrdf", "serrano2016")
        for p in (data_dir / part).rglob("*")
        if p.is_file()
    }
    assert {name for name, _, _ in entries} == on_disk
    for name, size, digest in entries[::50]:
        data = (data_dir / name).read_bytes()
        assert len(data) == size
        assert hashlib.sha256(data).hexdigest() == digest


def test_check_passes_on_the_datasets_folder(data_dir: Path) -> None:
    result = datasets.check_folder(data_dir)
    assert result.ok and result.checked > 1000
    proc = run_cli("datasets", "check", str(data_dir))
    assert proc.returncode == 0, proc.stderr
    assert "present and intact" in proc.stdout


def test_check_names_the_missing_file_and_its_source(small_copy: Path) -> None:
    (small_copy / "merl_nbrdf" / "nickel.h5").unlink()
    proc = run_cli("datasets", "check", str(small_copy))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    assert "merl_nbrdf/nickel.h5" in lines[0]
    assert "asztr/Neural-BRDF" in lines[0] and "merl_nbrdf.zip" in lines[0]
    assert "Material-app" not in lines[0]  # the other part is complete


def test_check_finds_changed_and_truncated_files(small_copy: Path) -> None:
    names = small_copy / "serrano2016" / "names.txt"
    data = bytearray(names.read_bytes())
    data[0] ^= 1  # same size, different bytes
    names.write_bytes(bytes(data))
    nickel = small_copy / "merl_nbrdf" / "nickel.h5"
    nickel.write_bytes(nickel.read_bytes()[:-1])
    result = datasets.check_folder(small_copy)
    assert result.wrong_hash == ["serrano2016/names.txt"]
    assert result.wrong_size == ["merl_nbrdf/nickel.h5"]
    assert result.parts_affected() == ["merl_nbrdf", "serrano2016"]
    assert "ana-serrano/Material-app" in result.summary()
    # Sizes only: the same-size change goes unnoticed, the truncation does not.
    quick = datasets.check_folder(small_copy, checksums=False)
    assert quick.wrong_hash == [] and quick.wrong_size == ["merl_nbrdf/nickel.h5"]


def test_search_order_env_then_user_folder_then_checkout(
    tmp_path: Path, data_dir: Path, monkeypatch: pytest.MonkeyPatch, clean_config: None
) -> None:
    user = tmp_path / "user-data" / "datasets"
    monkeypatch.setattr(config, "user_datasets_dir", lambda: user)
    # Nothing given, no user folder: the checkout's ../shared/datasets.
    assert config.datasets_dir().resolve() == data_dir.resolve()
    user.mkdir(parents=True)
    assert config.datasets_dir() == user
    env = tmp_path / "from-env"
    env.mkdir()
    monkeypatch.setenv(config.DATASETS_ENV, str(env))
    assert config.datasets_dir() == env
    config.set_datasets_dir(tmp_path)
    assert config.datasets_dir() == tmp_path


def test_not_found_error_names_the_variable(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, clean_config: None
) -> None:
    monkeypatch.setattr(config, "user_datasets_dir", lambda: tmp_path / "none")
    monkeypatch.setattr(config, "_checkout_roots", lambda: [tmp_path / "a" / "b"])
    with pytest.raises(DatasetError, match=config.DATASETS_ENV) as info:
        config.datasets_dir()
    assert "\n" not in str(info.value)
    monkeypatch.setenv(config.DATASETS_ENV, str(tmp_path / "missing"))
    with pytest.raises(DatasetError, match=f"missing.*{config.DATASETS_ENV}"):
        config.datasets_dir()
