"""The Dask path (meshtwin.parallel) on a real LocalCluster of two worker processes: the same files
as in-process generation bit for bit (workers writing, or --gather), a killed worker's task run
again, an interrupt closing the cluster and a rerun resuming, an unreachable scheduler refused on
one line, and the benchmark's twin tasks giving the in-process results."""

import os
import signal
import time
from pathlib import Path

import numpy as np
import psutil
import pytest

from meshtwin.cli import main
from meshtwin.parallel import Cluster, ClusterConfig, ClusterError, open_cluster, run_tasks
from meshtwin.synth import generate as gen
from meshtwin.synth.scenario import load_scenario
from tests.conftest import TINY, write_json


def _files(root: Path) -> dict[str, bytes]:
    """Every file of a scenario folder but the run's timing summary."""
    return {
        str(p.relative_to(root)): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.name != "summary.json"
    }


def _worker_children() -> list[psutil.Process]:
    """This process's Dask worker processes (spawned Python processes, not the resource
    tracker)."""
    out = []
    for p in psutil.Process().children(recursive=True):
        try:
            if "spawn_main" in " ".join(p.cmdline()):
                out.append(p)
        except psutil.NoSuchProcess:
            pass
    return out


@pytest.fixture(scope="module")
def cluster():
    with open_cluster(ClusterConfig(workers=2), log=lambda _: None) as c:
        yield c


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"workers": 0}, "workers: expected an integer >= 1"),
        ({"workers": True}, "workers: expected an integer >= 1"),
        ({"scheduler": "tcp://a b"}, "scheduler: expected an address"),
        ({"connect_timeout_s": 0}, "connect_timeout_s"),
    ],
)
def test_cluster_config_refuses_bad_values(kwargs, needle):
    with pytest.raises(ValueError, match=needle):
        ClusterConfig(**kwargs)


def test_one_worker_runs_in_process_in_order():
    config = ClusterConfig(workers=1)
    assert config.in_process and config.describe() == "in this process"
    seen = []
    with open_cluster(config) as c:
        assert c.in_process
        got = list(run_tasks(divmod, [7, 9, 11], c, args=(4,), progress=seen.append))
    assert got == [(0, (1, 3)), (1, (2, 1)), (2, (2, 3))] and seen == [1, 1, 1]


def test_a_cluster_writes_the_same_files_as_one_process(cluster, tiny_file, tiny_dataset, tmp_path):
    s = load_scenario(tiny_file)
    reference = _files(tiny_dataset)  # generated with --workers 1
    gen.generate_scenario(s, tmp_path / "write", cluster=cluster)
    assert _files(tmp_path / "write") == reference
    gathered = Cluster(ClusterConfig(workers=2, gather=True), cluster.client)
    gen.generate_scenario(s, tmp_path / "gather", cluster=gathered)
    assert _files(tmp_path / "gather") == reference


def test_wideband_samples_do_not_depend_on_the_blas_threads(cluster, tmp_path):
    """32 subcarriers make matrix products large enough for a multi-threaded BLAS to split them
    (other last bits than the workers' single-threaded one, before every task ran single-threaded).
    """
    wide = {**TINY, "radio": {**TINY["radio"], "subcarriers": 32}}
    s = load_scenario(write_json(tmp_path / "wide.json", wide))
    gen.generate_scenario(s, tmp_path / "here", cluster=ClusterConfig(workers=1))
    gen.generate_scenario(s, tmp_path / "there", cluster=cluster)
    assert _files(tmp_path / "there") == _files(tmp_path / "here")


def test_the_twin_tasks_give_the_in_process_results(cluster, tiny_ds):
    from meshtwin.benchmark.twins import TwinTaskSettings, twin_task
    from meshtwin.propagation.sionna_mesh import MeshSimConfig
    from meshtwin.recipe import TwinRecipe
    from meshtwin.reconstruct.meshing import MeshingConfig

    recipe = TwinRecipe(
        perception="noisy",
        noise="mild",
        meshing=MeshingConfig(completion="amodal", ue_body=True),
        recall_frames=2,
        gps_track_fixes=20,
    )
    settings = TwinTaskSettings(
        recipe=recipe,
        use_mesh=True,
        frame=True,
        sim_cfg=MeshSimConfig.of(max_depth=1, samples_per_src=5000),
    )
    rows = [0, 2]
    here = dict(run_tasks(twin_task, rows, None, args=(tiny_ds, settings)))
    there = dict(run_tasks(twin_task, rows, cluster, args=(tiny_ds, settings)))
    for pos in range(len(rows)):
        a, b = here[pos], there[pos]
        np.testing.assert_array_equal(a.point_profile, b.point_profile)
        np.testing.assert_array_equal(a.mesh_profile, b.mesh_profile)
        np.testing.assert_array_equal(a.mesh_l2_rank, b.mesh_l2_rank)
        np.testing.assert_array_equal(a.frame_l2_rank, b.frame_l2_rank)
        assert a.flags == b.flags
        assert len(a.twin.objects) == len(b.twin.objects)


def test_a_killed_worker_is_replaced_and_the_run_completes(tiny_file, tiny_dataset, tmp_path):
    s = load_scenario(tiny_file).with_overrides(num_samples=6)
    reference = tmp_path / "serial"
    gen.generate_scenario(s, reference, cluster=ClusterConfig(workers=1))
    killed = []
    with open_cluster(ClusterConfig(workers=2), log=lambda _: None) as c:
        pids = c.client.run(os.getpid)

        def kill_a_busy_worker(_n):
            if killed:
                return
            busy = [w for w, keys in c.client.processing().items() if keys]
            if busy:
                os.kill(pids[busy[0]], signal.SIGKILL)
                killed.append(busy[0])

        summary = gen.generate_scenario(s, tmp_path / "par", cluster=c, progress=kill_a_busy_worker)
    assert killed, "no worker was busy after the first sample"
    assert summary["written"] == 6
    assert _files(tmp_path / "par") == _files(reference)
    assert not list((tmp_path / "par").rglob("*.tmp"))


def test_an_interrupt_closes_the_cluster_and_a_rerun_resumes(tiny_file, tmp_path):
    s = load_scenario(tiny_file).with_overrides(num_samples=8)
    root = tmp_path / "out"

    def interrupt(_n):
        raise KeyboardInterrupt

    before = {p.pid for p in _worker_children()}  # the module's own cluster, if it is open

    def started_here():
        return [p for p in _worker_children() if p.pid not in before]

    with pytest.raises(KeyboardInterrupt):
        gen.generate_scenario(s, root, cluster=ClusterConfig(workers=2), progress=interrupt)
    deadline = time.monotonic() + 15
    while started_here() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not started_here(), "the LocalCluster's workers outlived the interrupt"
    finished = len(list((root / ".records").glob("sample_*.json")))
    assert 1 <= finished < 8
    assert len((root / "tiny.csv").read_text().splitlines()) == 1 + finished
    assert not list(root.rglob("*.tmp"))
    summary = gen.generate_scenario(s, root, cluster=ClusterConfig(workers=1))
    assert (summary["written"], summary["skipped"]) == (8 - finished, finished)
    gen.generate_scenario(s, tmp_path / "serial", cluster=ClusterConfig(workers=1))
    assert _files(root) == _files(tmp_path / "serial")


def test_an_unreachable_scheduler_fails_on_one_line(tiny_file, tmp_path, capsys):
    out = tmp_path / "out"
    t0 = time.monotonic()
    code = main(["synth", str(tiny_file), "--out", str(out), "--scheduler", "127.0.0.1:9"])
    waited = time.monotonic() - t0
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert err[-1].startswith("meshtwin synth: --scheduler 127.0.0.1:9: could not reach"), err
    assert "Traceback" not in "\n".join(err)
    assert waited < 15


def test_a_worker_missing_a_scene_file_names_it(tmp_path, capsys):
    (tmp_path / "scene.xml").write_text(
        """<scene version="2.1.0">
  <bsdf type="radio-material" id="mat-custom"><float name="relative_permittivity" value="3"/>
    <float name="conductivity" value="0.1"/></bsdf>
  <shape type="ply" id="kiosk_1"><string name="filename" value="kiosk.ply"/>
    <ref id="mat-custom" name="bsdf"/></shape>
</scene>"""
    )
    world = {
        "kind": "xml",
        "path": "scene.xml",
        "lanes_m": [8.0],
        "material_map": {"custom": "wood"},
    }
    scenario = write_json(tmp_path / "s.json", {**TINY, "ue": {"lanes": [0]}, "world": world})
    argv = ["synth", str(scenario), "--out", str(tmp_path / "out"), "--workers", "2"]
    assert main(argv) == 2
    lines = capsys.readouterr().err.replace("\r", "\n").splitlines()
    err = [ln for ln in lines if ln.strip() and not ln.startswith("tiny:")]
    assert len(err) == 1 and err[0].startswith("meshtwin synth: cannot load XML scene"), err
    assert "kiosk.ply" in err[0] and "file not found" in err[0]


def test_a_scheduler_without_workers_is_refused():
    from distributed import LocalCluster

    with LocalCluster(n_workers=0, processes=False, dashboard_address=None) as empty:
        with pytest.raises(ClusterError, match="has no workers"):
            with open_cluster(ClusterConfig(scheduler=empty.scheduler_address)):
                pass
