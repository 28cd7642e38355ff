"""The kept stages of a benchmark run (meshtwin.benchmark.resume): round trips, what invalidates
a kept stage, damaged files."""

import dataclasses
import pickle

import numpy as np
import pytest

from meshtwin.benchmark.resume import STAGE_FORMAT, StageStore, code_digest, run_digest


@pytest.fixture
def store(tmp_path):
    lines = []
    return StageStore(tmp_path / "stages", log=lines.append), lines


def test_a_kept_stage_loads_back_equal(store):
    st, lines = store
    value = {"ranks": np.arange(64)[::-1], "seconds": 1.5}
    path = st.save("method-x", "ab" * 32, value)
    assert path.is_file() and not list(path.parent.glob("*.tmp"))
    back = st.load("method-x", "ab" * 32)
    assert np.array_equal(back["ranks"], value["ranks"]) and back["seconds"] == 1.5
    assert any("loaded" in line for line in lines)


def test_another_digest_or_a_disabled_store_loads_nothing(store):
    st, _ = store
    st.save("twins", "ab" * 32, [1, 2, 3])
    assert st.load("twins", "cd" * 32) is None
    assert dataclasses.replace(st, enabled=False).load("twins", "ab" * 32) is None


def test_saving_a_new_version_removes_the_old_one(store):
    st, _ = store
    old = st.save("twins", "ab" * 32, 1)
    other = st.save("twins-mesh", "ab" * 32, 3)  # another stage whose name starts alike
    new = st.save("twins", "cd" * 32, 2)
    assert not old.exists() and new.exists() and other.exists()
    assert st.load("twins", "cd" * 32) == 2


def test_a_damaged_or_foreign_file_is_recomputed_not_fatal(store):
    st, lines = store
    path = st.save("twins", "ab" * 32, list(range(1000)))
    path.write_bytes(path.read_bytes()[:50])  # a run killed while another process copied it
    assert st.load("twins", "ab" * 32) is None
    assert "unreadable" in lines[-1] and "twins" in lines[-1]
    path.write_bytes(pickle.dumps({"format": "other/1", "digest": "ab" * 32, "value": 1}))
    assert st.load("twins", "ab" * 32) is None
    assert "another run" in lines[-1]
    path.write_bytes(pickle.dumps({"format": STAGE_FORMAT, "digest": "ef" * 32, "value": 1}))
    assert st.load("twins", "ab" * 32) is None


def test_a_value_that_cannot_be_kept_is_logged_and_leaves_no_file(store):
    st, lines = store
    assert st.save("method-x", "ab" * 32, lambda: 0) is None
    assert "not kept" in lines[-1]
    assert not list(st.root.iterdir())


def test_the_code_digest_follows_every_source_byte(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "a.py").write_text("x = 1\n")
    (pkg / "sub" / "b.py").write_text("y = 2\n")
    first = code_digest(pkg)
    assert code_digest(pkg) == first
    (pkg / "sub" / "b.py").write_text("y = 3\n")
    assert code_digest(pkg) != first
    assert len(code_digest()) == 64


@dataclasses.dataclass(frozen=True)
class _Split:
    name: str
    ds: object


@dataclasses.dataclass(frozen=True)
class _Data:
    scenarios: tuple
    test_keys: tuple
    cal_keys: tuple
    powers_test: np.ndarray
    powers_cal: np.ndarray


def _data(tmp_path, powers_test=None):
    root = tmp_path / "synth31"
    root.mkdir(exist_ok=True)
    (root / "fingerprint.json").write_text('{"scenario": {"seed": 1}}')
    ds = type("DS", (), {"root": root})()
    return _Data(
        (_Split("synth31", ds),),
        (("synth31", 0), ("synth31", 3)),
        (("synth31", 1),),
        np.ones((2, 64)) if powers_test is None else powers_test,
        np.ones((1, 64)),
    )


def test_the_run_digest_names_settings_data_and_seeds_but_not_placement(tmp_path):
    from meshtwin.benchmark import BenchmarkConfig

    cfg = BenchmarkConfig(scenarios=("a.json",))
    data = _data(tmp_path)
    base = run_digest(cfg, data, with_seeds=False)
    same = [
        dataclasses.replace(cfg, workers=4, scheduler="tcp://x:1", gather=True),
        dataclasses.replace(cfg, methods=("gps_los",), resume=False),
        dataclasses.replace(cfg, seeds=7),  # the twin stage does not depend on the seeds
    ]
    for c in same:
        assert run_digest(c, data, with_seeds=False) == base
    other = [
        dataclasses.replace(cfg, perception="oracle"),
        dataclasses.replace(cfg, mesh_samples_per_src=1000),
        dataclasses.replace(cfg, image_size=(64, 36)),
    ]
    for c in other:
        assert run_digest(c, data, with_seeds=False) != base
    seeded = run_digest(cfg, data, with_seeds=True)
    assert run_digest(dataclasses.replace(cfg, seeds=7), data, with_seeds=True) != seeded
    powers = np.ones((2, 64))
    powers[1, 5] = 2.0  # another measurement
    assert run_digest(cfg, _data(tmp_path, powers), with_seeds=False) != base
    (tmp_path / "synth31" / "fingerprint.json").write_text('{"scenario": {"seed": 2}}')
    assert run_digest(cfg, data, with_seeds=False) != base
    # the code digest taken at a run's start names the code, whatever changes on disk later
    changed = run_digest(cfg, data, with_seeds=False)
    assert run_digest(cfg, data, with_seeds=False, code=code_digest()) == changed
    assert run_digest(cfg, data, with_seeds=False, code="0" * 64) != changed


def test_load_or_run_computes_once_then_loads(store):
    st, _ = store
    calls = []

    def compute():
        calls.append(1)
        return {"x": 3}

    assert st.load_or_run("twins", "ab" * 32, compute) == ({"x": 3}, False)
    assert st.load_or_run("twins", "ab" * 32, compute) == ({"x": 3}, True)
    assert len(calls) == 1
    assert (
        dataclasses.replace(st, enabled=False).load_or_run("twins", "ab" * 32, compute)[1] is False
    )
    assert len(calls) == 2
