"""Interrupts of the benchmark commands, ``compare/paper_tables.py`` and ``meshtwin demo``:
SIGINT to the whole process group (Ctrl-C in a terminal), SIGTERM to the group (a service
manager's stop), SIGINT or SIGTERM to the main process alone (what a job scheduler sends), and
SIGKILL. Each is sent while the twin stage runs on a two-worker Dask cluster. After each: exit
130 with one line (SIGKILL: no line can be written), no process left behind, and a rerun of the
same command that ends in the files an uninterrupted run writes (the figures, tables and
results byte for byte, apart from the wall times and the list of resumed stages).

Each interrupted run starts from the uninterrupted run's data cache (``OUT/data`` and the run
marker, as a run stopped after its data stage leaves them), so that the interrupt lands in the
twin stage within seconds; ``tests/reliability/test_processes.py`` interrupts the generation."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from meshtwin.cli._outdir import RUN_MARKERS
from tests.processes import INTERRUPTS, check_interrupted, interrupt_run

REPO = Path(__file__).resolve().parents[2]

#: A small paper_tables run: the unseen and one seen scenario, point twins over two
#: perception seeds, so that the twin stage is two resumable stages.
PAPER_TABLES = [
    sys.executable,
    str(REPO / "compare" / "paper_tables.py"),
    "--scenarios",
    str(REPO / "scenes" / "synth31.json"),
    str(REPO / "scenes" / "synth32.json"),
    "--samples",
    "12",
    "--image",
    "64x36",
    "--seeds",
    "2",
    "--ground-truth-rays",
    "5000",
    "--ground-truth-depth",
    "1",
    "--methods",
    "gps_los",
    "gps_los_track",
    "dt_point",
    "--workers",
    "2",
]

#: The smallest demo whose adaptation rows can be fitted (10 calibration samples).
DEMO = [sys.executable, "-m", "meshtwin", "demo", "--samples", "8", "--workers", "2"]

#: Results keys that differ between any two runs: wall times, and which stages were loaded.
VOLATILE_RESULTS = ("timings_s", "method_seconds_per_test_sample", "resumed_stages")

#: Lines of report.md that hold wall times: its "Wall time" line and its seconds table.
VOLATILE_REPORT = ("Wall time", "Time per test sample", "| method | seconds |")


def _normalised(path: Path) -> bytes:
    if path.name == "results.json":
        data = json.loads(path.read_text())
        for key in VOLATILE_RESULTS:
            data.pop(key, None)
        return json.dumps(data, sort_keys=True).encode()
    if path.name == "report.md":
        lines = path.read_text().splitlines()
        cut = next((i for i, ln in enumerate(lines) if ln.startswith("## Time per")), len(lines))
        kept = [ln for ln in lines[:cut] if not ln.startswith(VOLATILE_REPORT)]
        return "\n".join(kept).encode()
    return path.read_bytes()


def _outputs(root: Path) -> dict[str, bytes]:
    """Every file a run wrote, except its caches (the kept stages and the generated data)."""
    return {
        str(p.relative_to(root)): _normalised(p)
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.relative_to(root).parts[0] not in ("stages", "data", "data-eval")
    }


def _from_data_of(whole: Path, part: Path) -> Path:
    """``part`` holding ``whole``'s data cache and run marker: a run stopped after its data."""
    shutil.copytree(whole / "data", part / "data")
    for marker in RUN_MARKERS.values():
        if (whole / marker).exists():
            shutil.copy2(whole / marker, part / marker)
    return part


def _run(argv, out: Path) -> None:
    done = subprocess.run([*argv, "--out", str(out)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]


@pytest.fixture(scope="module")
def paper_tables_whole(tmp_path_factory):
    out = tmp_path_factory.mktemp("pt") / "whole"
    _run(PAPER_TABLES, out)
    return out, _outputs(out)


#: The cases of the default suite (each costs about 30 s): Ctrl-C, and a kill's orphans; the
#: others are marked slow (``make test-all``).
FAST = ("sigint-group", "sigkill-main")


@pytest.mark.parametrize(
    "how", [h if h in FAST else pytest.param(h, marks=pytest.mark.slow) for h in INTERRUPTS]
)
def test_an_interrupted_paper_tables_run_ends_cleanly_and_resumes_to_the_same_files(
    paper_tables_whole, tmp_path, how
):
    whole, files = paper_tables_whole
    part = _from_data_of(whole, tmp_path / "part")
    # the second perception seed's twins are being built: the first seed's stage is kept
    code, err, children = interrupt_run(PAPER_TABLES, part, how, "stages/twins-seed0.*.pkl")
    check_interrupted(how, code, err, children, "paper_tables")
    assert not (part / "results.json").exists()
    _run(PAPER_TABLES, part)
    assert _outputs(part) == files


@pytest.fixture(scope="module")
def demo_whole(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo") / "whole"
    _run(DEMO, out)
    return out, _outputs(out)


@pytest.mark.slow
@pytest.mark.parametrize("how", list(INTERRUPTS))
def test_an_interrupted_demo_ends_cleanly_and_resumes_to_the_same_files(demo_whole, tmp_path, how):
    whole, files = demo_whole
    part = _from_data_of(whole, tmp_path / "part")
    code, err, children = interrupt_run(DEMO, part, how, "stages/twins-mesh-seed0.*.pkl")
    check_interrupted(how, code, err, children, "meshtwin demo")
    _run(DEMO, part)
    assert _outputs(part) == files
