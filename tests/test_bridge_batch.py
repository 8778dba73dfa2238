"""Cache keys, manifests and executors of the batch runner."""

from __future__ import annotations

import math

import pytest

from pipeline.bridge.batch import group_radii
from pipeline.bridge.cache import cache_key, code_digest, hash_file, source_digest
from pipeline.bridge.executors import DaskExecutor, LocalExecutor, SerialExecutor
from pipeline.bridge.manifest import read_manifest
from pipeline.errors import InputError


def work(x):
    """A pure function of the item; fails on negative items."""
    if x < 0:
        raise InputError(f"item {x} is negative")
    return {"x": x, "y": math.sin(x) * x ** 2}


def test_hash_changes_with_content_and_companions(tmp_path):
    v = tmp_path / "a.mraw"
    v.write_bytes(b"\0" * 1000)
    h0 = hash_file(v)
    v.write_bytes(b"\0" * 999 + b"\1")
    h1 = hash_file(v)
    assert h0 != h1
    (tmp_path / "a.cihx").write_text("<cih/>")
    assert hash_file(v) != h1                    # the header is part of the recording
    d = tmp_path / "frames"
    d.mkdir()
    (d / "f0.png").write_bytes(b"x")
    h2 = hash_file(d)
    (d / "f0.png").rename(d / "f1.png")
    assert hash_file(d) != h2                    # names matter (frame order)
    with pytest.raises(InputError):
        hash_file(tmp_path / "missing.avi")


def test_cache_key_is_canonical():
    a = cache_key(meta={"fps": 1000, "mm_per_px": 0.02}, settings={"segments": 40})
    b = cache_key(settings={"segments": 40.0}, meta={"mm_per_px": 0.02, "fps": 1000.0})
    assert a == b
    assert a != cache_key(meta={"fps": 1000, "mm_per_px": 0.021}, settings={"segments": 40})


def test_source_digest_follows_the_code_not_its_place(tmp_path):
    """The code digest in the cache keys changes with any source file's content or name, and not with
    where the package lies (a moved checkout keeps its cache)."""
    import shutil

    pkg = tmp_path / "a" / "track"
    pkg.mkdir(parents=True)
    (pkg / "x.py").write_text("A = 1\n")
    (pkg / "sub").mkdir()
    (pkg / "sub" / "y.py").write_text("B = 2\n")
    d0 = source_digest(pkg)
    shutil.copytree(pkg, tmp_path / "b" / "track")
    assert source_digest(tmp_path / "b" / "track") == d0
    (pkg / "sub" / "y.py").write_text("B = 3\n")
    assert source_digest(pkg) != d0
    (pkg / "sub" / "y.py").write_text("B = 2\n")
    (pkg / "sub" / "y.py").rename(pkg / "sub" / "z.py")
    assert source_digest(pkg) != d0
    assert code_digest("track") != code_digest("simulate")


def test_manifest_checks(tmp_path):
    m = tmp_path / "m.csv"
    m.write_text("id,video,fps,strip_length_mm\nd1,v/d1.avi,1000,12\nd2,/abs/d2.avi,,12\n")
    rows = read_manifest(m)
    assert rows[0].video == (tmp_path / "v" / "d1.avi").resolve()
    assert rows[0].meta == {"fps": 1000.0, "strip_length_mm": 12.0}
    assert "fps" not in rows[1].meta and str(rows[1].video) == "/abs/d2.avi"
    m.write_text("id,video\nd1,a.avi\nd1,b.avi\n")
    with pytest.raises(InputError, match="duplicate id 'd1'"):
        read_manifest(m)
    m.write_text("id,video,fps\nd1,a.avi,fast\n")
    with pytest.raises(InputError, match="fps = 'fast' is not a number"):
        read_manifest(m)
    m.write_text("name,video\nd1,a.avi\n")
    with pytest.raises(InputError, match="no 'id' column"):
        read_manifest(m)


def test_group_radii_splits_drop_sizes():
    r = [1.21, 1.50, 1.19, 1.52, 1.85, 1.49, 1.2]
    g = group_radii(r)
    assert g[0] == g[2] == g[6] and g[1] == g[3] == g[5] and len(set(g)) == 3


ITEMS = [0.5, 1.5, -1.0, 2.5, 3.0]


def _collect(ex):
    out = dict(ex.map_unordered(work, ITEMS))
    ex.close()
    return out


def _check(out):
    assert sorted(out) == list(range(len(ITEMS)))
    assert not out[2].ok and "item -1.0 is negative" in out[2].error
    for i, x in enumerate(ITEMS):
        if x >= 0:
            assert out[i].ok and out[i].value == work(x)


def test_local_process_pool_equals_serial():
    serial = _collect(SerialExecutor())
    _check(serial)
    local = _collect(LocalExecutor(2))
    _check(local)
    assert {i: o.value for i, o in local.items()} == {i: o.value for i, o in serial.items()}


def test_dask_cluster_equals_serial():
    from dask.distributed import LocalCluster
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None) as cluster:
        out = _collect(DaskExecutor(cluster.scheduler_address))
    _check(out)
    serial = _collect(SerialExecutor())
    assert {i: o.value for i, o in out.items()} == {i: o.value for i, o in serial.items()}
