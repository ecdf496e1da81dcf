"""A Ray cluster of two nodes on this machine (``ray.cluster_utils.Cluster``: a head and a worker
node, each its own raylet and object store, one CPU each), joined by ``--address``: the sweep's
tasks run on both nodes, each node gets the tile database through its own object store, and the
runs are the local ones."""

from __future__ import annotations

import json

import pandas as pd
import pytest

ray = pytest.importorskip("ray", reason="the distributed extra: pip install -e '.[distributed]'")
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def two_nodes():
    from ray.cluster_utils import Cluster

    if ray.is_initialized():
        ray.shutdown()
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    cluster.add_node(num_cpus=1)
    cluster.wait_for_nodes()
    yield cluster
    ray.shutdown()
    cluster.shutdown()


def test_a_sweep_on_two_nodes_writes_the_local_runs(two_nodes, tmp_path, monkeypatch):
    from wag.distributed.sweep import RaySweep
    from wag.experiments.runner import run_many

    monkeypatch.setenv("WAG_DATA", str(tmp_path / "data"))
    kw = dict(overrides={"n_particles": 2000, "max_steps": 5}, rerun=False, progress=False)
    seeds = [0, 1, 2, 3]
    local = run_many(["singapore"], ["wag"], seeds, tmp_path / "local", log=None, **kw)
    sweep = RaySweep(address=two_nodes.address)
    lines: list[str] = []
    on_ray = run_many(
        ["singapore"], ["wag"], seeds, tmp_path / "ray", log=lines.append, executor=sweep, **kw
    )
    assert ray.is_initialized() and len(ray.nodes()) == 2
    assert len({t["node_id"] for t in sweep.tasks}) == 2  # both nodes ran runs
    assert len(lines) == 4 and all(" on " in line for line in lines)
    for o, p in zip(local, on_ray):
        a, b = (
            pd.read_parquet(o.summary.with_suffix(".parquet")),
            pd.read_parquet(p.summary.with_suffix(".parquet")),
        )
        timing = [c for c in a.columns if c.startswith("t_")]
        pd.testing.assert_frame_equal(a.drop(columns=timing), b.drop(columns=timing))
        sa, sb = json.loads(o.summary.read_text()), json.loads(p.summary.read_text())
        assert sa["metrics"] == sb["metrics"] and sa["config_hash"] == sb["config_hash"]
