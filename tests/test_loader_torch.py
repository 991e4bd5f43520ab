"""The PyTorch wrapper of docs/loading.md, exactly as printed there, run through a real
``torch.utils.data.DataLoader`` with :func:`omnistereo.dataset.collate` on rigs of 2 and 3
cameras (issue 16 item 8). Skipped where torch is not installed (the project does not need
it; CI does not install it): `pip install torch==2.13.0` to run it."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from omnistereo import dataset as ds  # noqa: E402
from tests.test_dataset_integrity import TINY  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _readme_snippet() -> str:
    text = (ROOT / "docs" / "loading.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    mine = [b for b in blocks if "collate_fn=collate" in b and "import torch" in b]
    assert len(mine) == 1, "docs/loading.md's PyTorch wrapper is not where this test looks"
    return mine[0]


@pytest.mark.slow
@pytest.mark.parametrize("workers", [0, 2])
def test_readme_pytorch_wrapper_batches_ragged_rigs(tmp_path, monkeypatch, workers):
    spec = tmp_path / "spec.toml"
    spec.write_text(TINY.replace("cameras = 2", "cameras = [2, 3]"))
    out = tmp_path / "D"
    ds.generate(spec, out, limit=5, progress=False)
    monkeypatch.chdir(tmp_path)  # the snippet opens "D"
    code = _readme_snippet()
    if workers:  # the same loader with worker processes
        code = code.replace("collate_fn=collate)", f"collate_fn=collate, num_workers={workers})")
        assert f"num_workers={workers}" in code
    code = code.replace("for b in loader:", "seen = []\nfor b in loader:\n    seen.append(b)")
    ns: dict = {}
    exec(compile(code, "docs/loading.md", "exec"), ns)
    batches = ns["seen"]
    assert [len(b["index"]) for b in batches] == [4, 1]  # batch_size=4 over 5 samples
    data = ds.Dataset(out)
    counts = [len(data[i]["cameras"]) for i in range(len(data))]
    assert len(set(counts)) == 2, f"all samples had {counts[0]} cameras: padding not tested"
    x, mask = ns["x"], ns["mask"]  # the last batch's tensors, as the snippet made them
    assert isinstance(x, torch.Tensor) and x.dtype == torch.uint8 and mask.dtype == torch.bool
    b0 = batches[0]
    C = max(counts[:4])
    W = data[0]["labels"]["cameras"]["cam0"]["width"]
    assert b0["images"].shape == (4, C, W, W, 3)
    assert b0["camera_mask"].tolist() == [[k < n for k in range(C)] for n in counts[:4]]
    for i in range(4):
        s = data[i]
        for k, cam in enumerate(s["cameras"]):
            assert np.array_equal(b0["images"][i, k], s["images"][cam])
        for k in range(len(s["cameras"]), C):
            assert np.isnan(b0["depth"][i, k]).all() and not b0["images"][i, k].any()
