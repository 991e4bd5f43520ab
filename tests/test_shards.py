"""WebDataset shards of a finished dataset, read back by the webdataset library."""

from __future__ import annotations

import json

import pytest

from omnistereo import dataset as ds
from omnistereo.dataset.shards import export_webdataset, plan_shards, shard_urls
from scenes.errors import InputError
from tests.test_dataset import _spec


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    d = tmp_path_factory.mktemp("shards")
    out = d / "D"
    ds.generate(_spec(d, samples=2), out, workers=1, progress=False)
    return out


def test_plan_respects_count_and_bytes():
    assert plan_shards([5, 5, 5, 5, 5], 2, 100) == [[0, 1], [2, 3], [4]]
    assert plan_shards([60, 60, 10, 200, 1], 10, 100) == [[0], [1, 2], [3], [4]]


@pytest.mark.slow
def test_webdataset_reads_back_every_sample_byte_for_byte(tiny, tmp_path):
    wds = pytest.importorskip("webdataset")
    index = export_webdataset(tiny, tmp_path / "S", samples_per_shard=1)
    assert [s["samples"] for s in index["shards"]] == [[0, 0], [1, 1]]
    seen = {}
    for rec in wds.WebDataset(shard_urls(tmp_path / "S"), shardshuffle=False):
        seen[rec["__key__"]] = {k: v for k, v in rec.items() if not k.startswith("__")}
    assert sorted(seen) == ["0000000", "0000001"]
    for key, rec in seen.items():
        files = {p.name: p.read_bytes() for p in (tiny / "samples" / key).iterdir()}
        assert rec == files  # every file, under its own name, the same bytes
    meta = json.loads(seen["0000001"]["meta.json"])
    assert meta["index"] == 1
    # the same dataset gives the same shard bytes; the folder is replaced whole
    again = export_webdataset(tiny, tmp_path / "S", samples_per_shard=1)
    assert [s["sha256"] for s in again["shards"]] == [s["sha256"] for s in index["shards"]]


def test_a_dataset_that_does_not_verify_is_refused(tiny, tmp_path):
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(tiny, bad)
    png = next((bad / "samples" / "0000001").glob("*.png"))
    png.write_bytes(png.read_bytes()[:-1] + b"\0")
    with pytest.raises(InputError, match="does not verify"):
        export_webdataset(bad, tmp_path / "S")
    assert not (tmp_path / "S").exists()
    with pytest.raises(InputError, match="not a dataset"):
        export_webdataset(tmp_path, tmp_path / "S2")
    with pytest.raises(InputError):
        export_webdataset(tiny, tiny / "samples" / "x")  # inside its own input
    with pytest.raises(InputError, match="samples per shard"):
        export_webdataset(tiny, tmp_path / "S3", samples_per_shard=0)


def test_dataset_export_command(tiny, tmp_path, capsys):
    from omnistereo.cli import main

    out = tmp_path / "S"
    argv = ["dataset", "export", str(tiny), "--samples-per-shard", "1", "--out", str(out)]
    assert main(argv) == 0
    assert len(shard_urls(out)) == 2 and "2 shards" in capsys.readouterr().out
    for bad in (
        ["dataset", "export", str(tiny), "--workers", "2", "--out", str(tmp_path / "T")],
        ["dataset", "export", str(tiny)],
        ["dataset", str(tiny / "x.toml"), "--format", "webdataset", "--out", str(tmp_path / "T")],
    ):
        assert main(bad) == 2
        assert capsys.readouterr().err.count("\n") == 1
    assert not (tmp_path / "T").exists()
