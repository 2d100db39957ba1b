"""The artifact cache verifies what it reads, and a damaged file is refused with its path.

Each cached artifact (the dataset, the surrogate, a baseline fit) is written with a manifest of
its files' sizes and sha256. The property test damages one file of one artifact (or its
manifest) at random: truncated, extended, bytes flipped, emptied; the next run must set the
artifact aside and build it again, giving the very numbers of the undamaged cache, never one
computed from the damaged file. Derandomized, few examples (each rebuilds one tiny artifact).
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import tempfile
from pathlib import Path
from unittest import mock

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from tiny import TINY_RUN

from torchdh.artifacts import baseline_cache_path, prepare
from torchdh.config import compose_config
from torchdh.data import dataset_dir, load_dataset, load_or_build
from torchdh.surrogate import load_surrogate
from torchdh.surrogate.api import surrogate_dir
from torchdh.utils.io import manifest_path

BACKENDS = ["surrogate"]
BASELINES = ["water_curve"]


def _numbers(cfg) -> dict[str, object]:
    """What a run computes from the three artifacts: the dataset, the surrogate's weights, the curve."""
    artifacts = prepare(cfg, backends=BACKENDS, baselines=BASELINES)
    dataset = load_or_build(cfg, progress=False)
    return {
        "dataset": {key: dataset[key].clone() for key in dataset.keys()},
        "surrogate": load_surrogate(artifacts.surrogate_path).state_dict(),
        "water_curve": (artifacts.baselines["water_curve"]["alpha"], artifacts.baselines["water_curve"]["beta"]),
    }


def _assert_same(got: dict[str, object], want: dict[str, object]) -> None:
    for part in ("dataset", "surrogate"):
        assert got[part].keys() == want[part].keys(), part
        for key, value in want[part].items():
            assert torch.equal(got[part][key], value), f"{part}: {key}"
    assert got["water_curve"] == want["water_curve"]


@pytest.fixture(scope="module")
def reference():
    """The tiny run's config, its artifacts' folders and files in the session cache, and their numbers."""
    cfg = compose_config(TINY_RUN)
    numbers = _numbers(cfg)
    artifacts = prepare(cfg, backends=BACKENDS, baselines=BASELINES)
    entries = {
        "dataset": dataset_dir(cfg),
        "surrogate": surrogate_dir(cfg),
        "baseline fit": baseline_cache_path(cfg, "water_curve", artifacts.env),
    }
    return cfg, Path(os.environ["TORCHDH_CACHE"]), entries, numbers


def _files(entry: Path) -> list[Path]:
    files = sorted(p for p in entry.rglob("*") if p.is_file()) if entry.is_dir() else [entry]
    return [*files, manifest_path(entry)]


def _damage(path: Path, how: str, data: st.DataObject) -> None:
    raw = bytearray(path.read_bytes())
    if how == "truncate":
        raw = raw[: data.draw(st.integers(0, len(raw) - 1), label="kept bytes")]
    elif how == "extend":
        raw += data.draw(st.binary(min_size=1, max_size=64), label="appended")
    elif how == "flip":
        for at in data.draw(st.lists(st.integers(0, len(raw) - 1), min_size=1, max_size=4), label="flipped at"):
            raw[at] ^= data.draw(st.integers(1, 255), label="xor")
    else:
        raw = bytearray()
    path.write_bytes(bytes(raw))


@settings(max_examples=8, deadline=None, derandomize=True, database=None)
@given(what=st.sampled_from(["dataset", "surrogate", "baseline fit"]), data=st.data())
def test_a_damaged_artifact_is_set_aside_and_rebuilt_never_used(reference, what, data):
    cfg, cache, entries, want = reference
    entry = entries[what]
    victim = data.draw(st.sampled_from(_files(entry)), label="file")
    how = data.draw(st.sampled_from(["truncate", "extend", "flip", "empty"]), label="damage")
    with (
        tempfile.TemporaryDirectory(prefix="torchdh-damaged-cache-") as tmp,
        mock.patch.dict(os.environ, {"TORCHDH_CACHE": tmp}),
    ):
        for kind in ("datasets", "surrogates", "baselines"):
            shutil.copytree(cache / kind, Path(tmp) / kind, ignore=shutil.ignore_patterns("*.lock", "*.damaged-*"))
        copy = Path(tmp) / victim.relative_to(cache)
        _damage(copy, how, data)
        _assert_same(_numbers(cfg), want)
        aside = list((Path(tmp) / entry.relative_to(cache)).parent.glob(f"{entry.name}.damaged-*"))
        if copy != manifest_path(Path(tmp) / entry.relative_to(cache)):  # a changed manifest may still be valid
            assert len(aside) == 2, f"{copy} was damaged ({how}) but nothing was set aside"


def test_a_hand_edited_baseline_fit_is_refitted_with_a_warning(reference, caplog, tmp_path, monkeypatch):
    cfg, cache, entries, want = reference
    monkeypatch.setenv("TORCHDH_CACHE", str(tmp_path))
    (tmp_path / "surrogates").symlink_to(cache / "surrogates")  # read only: the fit under test is the baseline's
    (tmp_path / "datasets").symlink_to(cache / "datasets")
    fit = tmp_path / entries["baseline fit"].relative_to(cache)
    fit.parent.mkdir(parents=True)
    shutil.copy2(entries["baseline fit"], fit)
    shutil.copy2(manifest_path(entries["baseline fit"]), manifest_path(fit))
    record = json.loads(fit.read_text())
    fit.write_text(json.dumps({**record, "alpha": 10 * record["alpha"]}, indent=2) + "\n")
    with caplog.at_level(logging.WARNING, logger="torchdh.utils.io"):
        artifacts = prepare(cfg, backends=BACKENDS, baselines=BASELINES)
    assert (artifacts.baselines["water_curve"]["alpha"], artifacts.baselines["water_curve"]["beta"]) == want[
        "water_curve"
    ]
    assert f"the cached baseline fit {fit} is not used" in caplog.text and "sha256" in caplog.text


@pytest.mark.parametrize("damage", ["truncated", "empty", "random bytes"])
def test_a_damaged_surrogate_file_is_refused_with_its_path(reference, tmp_path, damage):
    good = (reference[2]["surrogate"] / "surrogate.pt").read_bytes()
    path = tmp_path / "surrogate.pt"
    path.write_bytes({"truncated": good[: len(good) // 2], "empty": b"", "random bytes": os.urandom(len(good))}[damage])
    with pytest.raises(ValueError, match=f"cannot load the surrogate checkpoint {path} .*delete it and fit it again"):
        load_surrogate(path)


def test_a_damaged_dataset_folder_is_refused_with_its_path_and_never_changed(reference, tmp_path):
    folder = tmp_path / "dataset"
    shutil.copytree(reference[2]["dataset"], folder)
    tensor = folder / "data" / "indoor_temp.memmap"
    tensor.write_bytes(tensor.read_bytes()[:100])
    with pytest.raises(ValueError, match=f"the dataset {folder} is damaged"):
        load_dataset(folder)
    assert tensor.stat().st_size == 100  # read-only: the short file is not zero-extended in place
    (folder / "data" / "meta.json").write_text('{"indoor_temp": {"shape": [6,')
    with pytest.raises(ValueError, match=f"the dataset {folder} is damaged .*JSONDecodeError"):
        load_dataset(folder)


def _damaged_torch_files(folder: Path, names: tuple[str, ...], content: dict, damage: str) -> None:
    """Write ``content`` with torch.save under each name in ``folder``, then damage the file: ``truncate`` (half
    of it), ``empty`` or ``garbage``."""
    for name in names:
        path = folder / name
        torch.save(content, path)
        data = path.read_bytes()
        path.write_bytes({"truncate": data[: len(data) // 2], "empty": b"", "garbage": b"\x00not torch" * 50}[damage])


@pytest.mark.parametrize("damage", ["truncate", "empty", "garbage"])
def test_a_damaged_checkpoint_or_agent_file_is_refused_with_its_path_and_what_to_do(tmp_path, damage):
    """A truncated checkpoint gave PytorchStreamReader's error, an empty one EOFError: neither named the file."""
    from torchdh.agents.checkpoint import restore
    from torchdh.agents.policy import load_agent_file

    content = {"format": "torchdh-dqn-1", "weights": torch.zeros(1000)}
    _damaged_torch_files(tmp_path, ("checkpoint.pt", "agent.pt"), content, damage)
    with pytest.raises(ValueError, match=r"training checkpoint .*checkpoint\.pt.*resume=false"):
        restore(tmp_path / "checkpoint.pt", True, None, None, None, None, [0])
    with pytest.raises(ValueError, match=r"agent file .*agent\.pt.*train again"):
        load_agent_file(tmp_path / "agent.pt")


@pytest.mark.parametrize("damage", ["truncate", "empty", "garbage"])
def test_a_damaged_surrogate_fit_checkpoint_or_dataset_chunk_is_refused_naming_it(tmp_path, damage):
    """The surrogate fit's resume point and a dataset build's finished chunks gave the library's raw error."""
    from torchdh.data.dataset import _read_chunk
    from torchdh.surrogate.train import _load_checkpoint

    content = {"fingerprint": "x", "model": torch.zeros(1000)}
    _damaged_torch_files(tmp_path, ("checkpoint.pt", "chunk_0000000.pt"), content, damage)
    with pytest.raises(ValueError, match=r"surrogate fit checkpoint .*checkpoint\.pt.*resume=false"):
        _load_checkpoint(tmp_path / "checkpoint.pt", "x", None, None)
    with pytest.raises(ValueError, match=r"dataset chunk .*chunk_0000000\.pt.*delete it"):
        _read_chunk(tmp_path / "chunk_0000000.pt")
