"""Regenerate the paper's Tables I-III on the synthetic benchmark (protocol: compare/README.md).

Every method (GPS-LoS, end-to-end, DT point, DT-Adapt, DT-mesh, DT-mesh-Adapt,
DT-mesh-Calibrated) on the four scenarios; writes table1_dba.{md,csv},
table2_l1_accuracy.{md,csv}, table3_l2_power_loss_db.{md,csv}, results.json, report.md and
figures into --out, with the paper's own numbers (measured on the real DeepSense 6G data) beside.

    .venv/bin/python compare/paper_tables.py --out runs/paper --eval     # held out: report this
    .venv/bin/python compare/paper_tables.py --out runs/paper            # development data
    .venv/bin/python compare/paper_tables.py --out runs/small --samples 120 --image 480x270
    .venv/bin/python compare/paper_tables.py --out /shared/paper --scheduler tcp://10.0.0.5:8786
"""

from __future__ import annotations

import argparse
import sys
import time

from tqdm import tqdm

from meshtwin.benchmark import BenchmarkConfig, method_names, run_benchmark, scenario_files
from meshtwin.benchmark.protocol import SCENARIO_SET_HELP, SCENARIO_SETS
from meshtwin.cli._common import (
    caused_by_interrupt,
    cluster_config,
    cluster_options,
    report_interrupt,
    resume_option,
    sigterm_as_interrupt,
    split_option,
)
from meshtwin.cli._outdir import RUN_MARKERS, check_out, force_option
from meshtwin.constants import MEASUREMENT_SUBCARRIERS


def _size(text: str) -> tuple[int, int]:
    w, h = (int(v) for v in text.lower().split("x"))
    return w, h


def main(argv=None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__.splitlines()[0],
        parents=[resume_option(), split_option(), force_option(), cluster_options()],
    )
    p.add_argument(
        "--out",
        default="runs/paper",
        help="run folder: created, or an earlier paper_tables run (resumed from the stages kept "
        "in OUT/stages, data cached in OUT/data); another non-empty folder needs --force",
    )
    p.add_argument(
        "--set",
        dest="scenario_set",
        choices=list(SCENARIO_SETS),
        default="default",
        help=SCENARIO_SET_HELP,
    )
    p.add_argument("--scenarios", nargs="+", default=None, help="scenario files (instead of --set)")
    p.add_argument(
        "--stride", type=int, default=1, help="keep every stride-th sample of each scenario (1)"
    )
    p.add_argument(
        "--samples",
        type=int,
        default=None,
        help="samples per scenario (default: each scenario's num_samples)",
    )
    p.add_argument("--image", type=_size, default=None, metavar="WxH", help="image size override")
    p.add_argument("--calibration", type=int, default=100, help="calibration samples (100)")
    p.add_argument(
        "--seeds",
        type=int,
        default=3,
        help="repeats of the stochastic methods and, with the noisy perception, of its draws: "
        "every twin row is a mean and standard deviation over the seeds (3; paper 10)",
    )
    p.add_argument("--perception", choices=["oracle", "noisy"], default="noisy")
    p.add_argument("--noise", default="mild", help="noise preset of the noisy perception")
    p.add_argument(
        "--e2e-image",
        type=_size,
        default=(224, 128),
        metavar="WxH",
        help="end-to-end network input size (224x128)",
    )
    p.add_argument("--e2e-epochs", type=int, default=15)
    p.add_argument("--methods", nargs="+", choices=method_names(), default=list(method_names()))
    p.add_argument(
        "--ground-truth-rays",
        type=int,
        default=None,
        help="override the ground truth's rays per UE (tiny runs only)",
    )
    p.add_argument(
        "--ground-truth-depth",
        type=int,
        default=None,
        help="override the ground truth's max depth (tiny runs only)",
    )
    p.add_argument("--mesh-rays", type=int, default=200_000, help="mesh-mode rays per UE")
    p.add_argument(
        "--mesh-subcarriers",
        type=int,
        default=None,
        help="frequencies the mesh mode averages beam powers over (default: 32 for the default "
        "and uniform sets' wideband receiver, 1 for the harsh set's narrowband one)",
    )
    p.add_argument(
        "--mesh-combining",
        choices=["incoherent", "coherent"],
        default="incoherent",
        help="how the mesh rows add paths up in a beam: incoherent (default; the expected power "
        "over the paths' unknown relative phases) or coherent (exact geometry); the "
        "dt_mesh_coherent row always adds coherently",
    )
    p.add_argument("--material-samples", type=int, default=10)
    p.add_argument("--material-iterations", type=int, default=15)
    p.add_argument("--sgd-epochs", type=int, default=3000)
    a = p.parse_args(argv)
    w, h = a.e2e_image
    cluster = cluster_config(a)
    cfg = BenchmarkConfig(
        scenarios=tuple(a.scenarios) if a.scenarios else scenario_files(a.scenario_set),
        stride=a.stride,
        samples_per_scenario=a.samples,
        image_size=a.image,
        calibration=a.calibration,
        seeds=a.seeds,
        split=a.split,
        perception=a.perception,
        noise=a.noise,
        e2e_image_size=(h, w),
        e2e_epochs=a.e2e_epochs,
        methods=tuple(a.methods),
        ground_truth_samples_per_src=a.ground_truth_rays,
        ground_truth_max_depth=a.ground_truth_depth,
        mesh_samples_per_src=a.mesh_rays,
        mesh_subcarriers=a.mesh_subcarriers
        or (MEASUREMENT_SUBCARRIERS if a.scenario_set != "harsh" else 1),
        mesh_combining=a.mesh_combining,
        material_samples=a.material_samples,
        material_iterations=a.material_iterations,
        sgd_epochs=a.sgd_epochs,
        workers=cluster.workers,
        scheduler=cluster.scheduler,
        gather=cluster.gather,
        resume=not a.fresh,
    )
    t0 = time.perf_counter()
    try:
        check_out(a.out, "paper_tables", force=a.force)
        with sigterm_as_interrupt():
            run_benchmark(
                cfg,
                a.out,
                log=lambda m: print(f"paper_tables: {m}", flush=True),
                progress=lambda it, **kw: tqdm(it, leave=False, **kw),
                marker=RUN_MARKERS["paper_tables"],
            )
    except Exception as err:
        if not (caused_by_interrupt(err) or isinstance(err, (ValueError, OSError))):
            raise
        if caused_by_interrupt(err):
            return report_interrupt("paper_tables")
        print(f"paper_tables: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return report_interrupt("paper_tables")
    print(f"paper_tables: done in {time.perf_counter() - t0:.0f} s; {a.out}/report.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
