"""The reference pages' code runs as printed: the numpy-only reader of docs/conventions.md on a
small dataset (its depth, no-hit and channel-order claims checked against the loader)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from omnistereo import dataset as ds
from tests.test_dataset_integrity import TINY

ROOT = Path(__file__).resolve().parents[1]


def _snippet(page: str, marker: str) -> str:
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "docs" / page).read_text(), flags=re.S)
    mine = [b for b in blocks if marker in b]
    assert len(mine) == 1, f"docs/{page}: the snippet with {marker!r} is not where this looks"
    return mine[0]


@pytest.mark.slow
def test_numpy_only_reader_reads_what_the_loader_reads(tmp_path, monkeypatch, capsys):
    spec = tmp_path / "spec.toml"
    spec.write_text(
        TINY.replace("samples = 6", "samples = 1")
        .replace("spp = 4", "spp = 1")
        .replace('outputs = ["png8", "depth"]', 'outputs = ["png8", "depth", "position", "npy"]')
    )
    ds.generate(spec, tmp_path / "D", limit=1, progress=False)
    monkeypatch.chdir(tmp_path)  # the snippet opens "D"
    ns: dict = {}
    exec(compile(_snippet("conventions.md", "np.load"), "docs/conventions.md", "exec"), ns)
    sample = ds.Dataset(tmp_path / "D")[0]
    cam = sample["cameras"][-1]  # the snippet's last camera
    assert np.array_equal(ns["img"], sample["images"][cam])  # RGB, as the loader gives it
    assert np.array_equal(np.isnan(ns["depth"]), np.isnan(sample["depth"][cam]))
    miss = np.isnan(sample["depth"][cam])
    assert miss.any() and (~miss).any()
    assert (sample["position"][cam][miss] == 0).all()  # the files' no-hit position: (0, 0, 0)
    assert np.isnan(ns["position"][miss]).all()
    assert len(capsys.readouterr().out.splitlines()) == len(sample["cameras"])
