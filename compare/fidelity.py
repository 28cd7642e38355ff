"""Fidelity ladder: where the twin's beam choice loses against the best possible one.

On the same N samples of one synthetic dataset (a fixed, seeded, evenly spread choice, or with
--test-split the test samples a benchmark run scored on its scenario), each
row ranks the 64 L2 beams and is scored against the measured (noisy) powers: ``ceiling`` (the
noise-free true beam powers), ``true_world`` (the generator's true scene re-traced with the mesh
twin's solver settings; needs --scenario), ``oracle`` and ``noisy_mild`` (per-frame mesh twins
from oracle / noisy-mild perception, Sionna RT), ``gps_los`` and, on data with deployment
errors, one row per error source (the twin told its true value: ``noisy_mild+all+true_heading``,
``+true_camera``, ``+true_lens``, ``+true_lag``, ``+true_codebook``, ``+true_site``). Columns:
n, DBA, top-1, p50/p95 top-1 power loss [dB] and DBA per condition (LoS / blocked, UE in / out
of the camera's view, UE beyond the beams' steering span). See ``meshtwin.benchmark.fidelity``.
Writes OUT/fidelity.json and OUT/fidelity.md and prints the table.

    .venv/bin/python compare/fidelity.py runs/demo/data/synth31 --samples 20 --out runs/fid \\
        --scenario scenes/synth31.json
    .venv/bin/python compare/fidelity.py runs/demo/data/synth33 --test-split \\
        runs/demo/results.json --out runs/fid33 --rows ceiling,noisy_mild+all
"""

from __future__ import annotations

import argparse
import sys
import time


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument(
        "data_dir", metavar="DATA_DIR", help="dataset folder written by `meshtwin synth`"
    )
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument(
        "--samples",
        type=int,
        metavar="N",
        help="samples evaluated by every row: a seeded, evenly spread choice (at most the "
        "dataset's size)",
    )
    which.add_argument(
        "--test-split",
        metavar="RESULTS_JSON",
        help="evaluate exactly the test samples that a benchmark run scored on this dataset's "
        "scenario (read from the run's results.json), so that the ladder's rows compare with "
        "the benchmark's table",
    )
    p.add_argument("--out", required=True, help="output folder (fidelity.json, fidelity.md)")
    p.add_argument(
        "--scenario",
        default=None,
        metavar="SCENARIO_FILE",
        help="the scenario file the data were generated from (checked against summary.json and "
        "site.json); needed by the true_world row, which is skipped without it",
    )
    p.add_argument(
        "--rays",
        type=int,
        default=50_000,
        metavar="R",
        help="mesh-mode rays per source, also used by true_world (default 50000)",
    )
    p.add_argument(
        "--max-depth",
        type=int,
        default=2,
        metavar="D",
        help="mesh-mode interactions per path, also used by true_world (default 2)",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        metavar="S",
        help="seed of the sample choice and base seed of the noisy perception (default 0)",
    )
    p.add_argument(
        "--subcarriers",
        type=int,
        default=None,
        metavar="M",
        help="frequencies the twin rows' mesh mode averages beam powers over (default 32, the "
        "default scenarios' wideband receiver; 1 for the harsh set's narrowband one)",
    )
    p.add_argument(
        "--rows",
        default=None,
        metavar="A,B,...",
        help="ladder rows to evaluate, comma-separated (default: all, in ladder order)",
    )
    return p


def main(argv=None) -> int:
    a = _parser().parse_args(argv)
    from meshtwin.benchmark.fidelity import (
        FidelityError,
        FidelitySettings,
        benchmark_test_rows,
        fidelity_markdown,
        open_synthetic_dataset,
        run_ladder,
        write_fidelity,
    )

    t0 = time.perf_counter()
    rows = None if a.rows is None else tuple(r.strip() for r in a.rows.split(",") if r.strip())
    try:
        chosen = None
        if a.test_split is not None:
            ds, _ = open_synthetic_dataset(a.data_dir)
            chosen = tuple(benchmark_test_rows(a.test_split, ds.site.name, len(ds)).tolist())
        settings = FidelitySettings(
            samples=a.samples,
            max_depth=a.max_depth,
            samples_per_src=a.rays,
            seed=a.seed,
            rows=rows,
            subcarriers=a.subcarriers,
            dataset_rows=chosen,
        )
        record = run_ladder(
            a.data_dir, settings, a.scenario, log=lambda m: print(m, file=sys.stderr, flush=True)
        )
    except FidelityError as err:
        print(f"fidelity: {err}", file=sys.stderr)
        return 2
    js, md = write_fidelity(record, a.out)
    print(fidelity_markdown(record))
    print(f"fidelity: wrote {js} and {md} in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
