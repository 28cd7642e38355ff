"""``meshtwin demo``: the whole benchmark at reduced size, with a report."""

from __future__ import annotations

import argparse

from meshtwin.benchmark.protocol import DEMO_STRIDE, SCENARIO_SET_HELP, SCENARIO_SETS
from meshtwin.cli._common import (
    HelpFormatter,
    cluster_config,
    cluster_options,
    out_option,
    resume_option,
    samples_option,
    split_option,
)
from meshtwin.cli._outdir import RUN_MARKERS, check_out, force_option

__all__ = ["add_parser", "run"]

_DESCRIPTION = """\
Generate the four synthetic scenarios at reduced size (every 12th sample at
320x180, cached between runs), build twins (one set per seed: each seed is a
perception draw), run the demo's rows (the ceiling, GPS-LoS, GPS-LoS-track,
end-to-end, DT point and DT-Adapt, DT-mesh, DT-mesh-hedged, DT-mesh-Adapt-beams,
the site-trained GPS-kNN and GPS-MLP;
--all-methods for every registered one), print the paper's three tables and
write report.md, results.json and figures into --out. About 8 minutes from
nothing on a 2-core CPU (7.3 min measured). The full benchmark is compare/paper_tables.py.
"""


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Declare ``demo`` and its options."""
    p = subparsers.add_parser(
        "demo",
        help="the whole benchmark at reduced size, with a report (make demo)",
        description=_DESCRIPTION,
        formatter_class=HelpFormatter,
        parents=[
            out_option(
                "run folder (default runs/demo): created, or an earlier demo run whose files "
                "are replaced (other files kept); another non-empty folder needs --force",
                default="runs/demo",
            ),
            force_option(),
            samples_option(
                "take the first N samples of each scenario instead of every "
                f"{DEMO_STRIDE}th of its samples (the default)"
            ),
            resume_option(),
            split_option(),
            cluster_options(),
        ],
    )
    p.add_argument(
        "--set",
        dest="scenario_set",
        choices=list(SCENARIO_SETS),
        default="default",
        help=SCENARIO_SET_HELP,
    )
    p.add_argument(
        "--all-methods",
        action="store_true",
        help="run every registered method, the ablations and DT-mesh-Calibrated included "
        "(several times longer)",
    )
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Run the benchmark with a progress bar, then print its three tables."""
    import dataclasses
    import time
    from pathlib import Path

    from tqdm import tqdm

    from meshtwin.benchmark import demo_config, run_benchmark

    check_out(args.out, "demo", force=args.force)
    cluster = cluster_config(args)
    cfg = dataclasses.replace(
        demo_config(args.scenario_set),
        workers=cluster.workers,
        scheduler=cluster.scheduler,
        gather=cluster.gather,
        resume=not args.fresh,
        split=args.split,
    )
    if args.all_methods:
        cfg = dataclasses.replace(cfg, methods=None)
    if args.samples:
        cfg = dataclasses.replace(cfg, samples_per_scenario=args.samples, stride=1)
    size = f"the first {args.samples}" if args.samples else f"every {cfg.stride}th of the"
    t0 = time.perf_counter()
    print(
        f"meshtwin demo: the benchmark at reduced size ({size} samples of each {args.scenario_set}"
        f" scenario at {cfg.image_size[0]}x{cfg.image_size[1]}, {cfg.split} data, {cfg.seeds} "
        f"seeds) -> {args.out}"
    )
    run_benchmark(
        cfg,
        args.out,
        log=lambda m: print(f"meshtwin demo: {m}", flush=True),
        progress=lambda it, **kw: tqdm(it, leave=False, **kw),
        marker=RUN_MARKERS["demo"],
    )
    out = Path(args.out)
    for name in ("table1_dba", "table2_l1_accuracy", "table3_l2_power_loss_db"):
        print()
        print((out / f"{name}.md").read_text())
    print(
        f"meshtwin demo: done in {time.perf_counter() - t0:.0f} s; report: {out / 'report.md'}, "
        f"results: {out / 'results.json'}"
    )
    return 0
