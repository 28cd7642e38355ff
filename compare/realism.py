"""Realism table: GPS-LoS on the synthetic scenarios beside the paper's real-data numbers.

For each scenario: GPS-LoS's L1 top-1/top-2 accuracy and L2 top-1 power loss (p50, p95) over all
generated samples, next to the real scenario's numbers (paper, Tables II and III), and the shares
of samples whose best beam is an edge beam, whose UE is beyond the codebook's steering span, out
of the camera's view, or behind a blocked line of sight; then the L2 codebook's properties.
Writes OUT/realism.json and OUT/realism.md and prints the table.

The data are generated into OUT/data (reused on a rerun): by default every sample of each
scenario (about 27 min for the four default scenarios on 2 cores), or thinned by --stride to every
stride-th sample for a quick look. A thinned set keeps every pass but misjudges the tails:
blockage comes in passes and a scenario has only 16-26 of them, so its 95th-percentile loss can
move by decibels. Images are rendered small (GPS-LoS does not look at them).

    .venv/bin/python compare/realism.py --out runs/realism                 # default scenarios
    .venv/bin/python compare/realism.py --set harsh --out runs/realism-harsh
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from meshtwin._io import atomic_write
from meshtwin.benchmark.protocol import SCENARIO_SET_HELP, SCENARIO_SETS, scenario_files
from meshtwin.benchmark.realism import realism_markdown, scenario_realism


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WxH (e.g. 160x90), got {text!r}") from None
    return w, h


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="runs/realism", help="output folder (data cached in OUT/data)")
    p.add_argument(
        "--set",
        dest="scenario_set",
        choices=list(SCENARIO_SETS),
        default="default",
        help=SCENARIO_SET_HELP,
    )
    p.add_argument("--scenarios", nargs="+", default=None, help="scenario files (instead of --set)")
    p.add_argument(
        "--samples",
        type=int,
        default=None,
        help="samples of the full scenario that the stride thins (default: each file's)",
    )
    p.add_argument(
        "--stride",
        type=int,
        default=1,
        help="keep every stride-th sample (default 1: all; e.g. 6 for a quick look whose 95th "
        "percentiles are unreliable)",
    )
    p.add_argument("--image", type=_size, default=(160, 90), metavar="WxH", help="image size")
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="Dask worker processes of the generation (default: one per CPU core; 1: in-process)",
    )
    a = p.parse_args(argv)
    from meshtwin.beams.hardware import codebook_properties
    from meshtwin.data import read_scenario
    from meshtwin.parallel import ClusterConfig
    from meshtwin.synth.generate import generate_scenario
    from meshtwin.synth.scenario import ScenarioError, load_scenario

    files = a.scenarios or scenario_files(a.scenario_set)
    out = Path(a.out)
    rows, codebook = {}, None
    t0 = time.perf_counter()
    for f in files:
        try:
            s = load_scenario(f)
        except ScenarioError as err:
            print(f"realism: {err}", file=sys.stderr)
            return 2
        changes = {"image_width_px": a.image[0], "image_height_px": a.image[1]}
        if a.samples:
            changes["num_samples"] = a.samples
        s = s.with_overrides(**changes)
        folder = out / "data" / s.name
        summary = generate_scenario(
            s, folder, cluster=ClusterConfig(workers=a.workers), stride=a.stride
        )
        print(
            f"realism: {s.name}: {summary['written']} generated, {summary['skipped']} reused "
            f"(every {a.stride}th of {s.num_samples})",
            flush=True,
        )
        ds = read_scenario(folder)
        rows[s.name] = scenario_realism(ds)
        if codebook is None:
            codebook = codebook_properties(ds.site.l2)
    md = realism_markdown(rows, codebook)
    out.mkdir(parents=True, exist_ok=True)
    record = {
        "scenarios": rows,
        "codebook": codebook,
        "stride": a.stride,
        "files": [str(Path(f)) for f in files],
        "wall_s": time.perf_counter() - t0,
    }
    with atomic_write(out / "realism.json") as fh:
        json.dump(record, fh, indent=1)
    with atomic_write(out / "realism.md") as fh:
        fh.write(md)
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
