"""A sweep on a two-node Ray cluster (`ray.cluster_utils.Cluster`, both nodes on this machine):
the jobs run on both nodes, each node recognised by a resource tagged on it, and the results
equal a serial run's; the same command pointed at the cluster by --address gives the same JSON.
"""

from __future__ import annotations

import json

import pytest

from physics_bridge.parallel import Executor, run_jobs

ray = pytest.importorskip("ray", reason='Ray is not installed (pip install "physics-bridge[scale]")')
from ray.cluster_utils import Cluster  # noqa: E402 - only with Ray installed

TAGS = ("node_a", "node_b")  # a custom resource on each node, to tell the nodes apart


@pytest.fixture(scope="module")
def cluster():
    if ray.is_initialized():
        pytest.skip("this process is already connected to Ray")
    c = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "resources": {TAGS[0]: 1},
                                                      "include_dashboard": False})
    c.add_node(num_cpus=1, resources={TAGS[1]: 1})
    c.wait_for_nodes()
    try:
        yield c
    finally:
        if ray.is_initialized():
            ray.shutdown()
        c.shutdown()


def _robustness_jobs():
    from training.policy import resolve
    from training.robustness import robustness_jobs

    return robustness_jobs(str(resolve("reach_pybullet")), "Reach", ["mujoco", "pybullet"], 4,
                           1_000_000, ["nominal", "obs noise 5 mm"], per_job=2)


@pytest.mark.slow
def test_jobs_run_on_both_nodes_with_the_serial_results(cluster):
    from training.robustness import robustness_job

    jobs = _robustness_jobs()  # 8 jobs of 2 episodes
    serial = run_jobs(robustness_job, jobs).results
    ray.init(address=cluster.address)  # kept open by the sweep, to read the nodes afterwards
    try:
        sweep = run_jobs(robustness_job, jobs, Executor("ray", address=cluster.address))
        # each job's node id is the node that carries one of the tags: both tags took jobs
        tag_of = {n["NodeID"]: next(t for t in TAGS if t in n["Resources"])
                  for n in ray.nodes() if n["Alive"]}
    finally:
        ray.shutdown()
    assert sweep.results == serial
    assert len(tag_of) == 2
    ran_on = [tag_of[r.node] for r in sweep.records]
    assert set(ran_on) == set(TAGS), ran_on


@pytest.mark.slow
def test_a_command_pointed_at_the_cluster_gives_the_serial_json(cluster, tmp_path, capsys):
    from commands.cli import main

    argv = ["robustness", "reach_pybullet", "--env", "Reach", "--episodes", "4",
            "--episodes-per-job", "2", "--no-progress", "--json"]
    assert main(argv + [str(tmp_path / "serial.json")]) == 0
    assert main(argv + [str(tmp_path / "cluster.json"), "--address", cluster.address]) == 0
    capsys.readouterr()
    serial, on_cluster = (json.loads((tmp_path / f"{n}.json").read_text())
                          for n in ("serial", "cluster"))
    assert on_cluster == serial
