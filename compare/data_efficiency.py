"""Data efficiency: DBA of the site-trained rows against N, the site's labelled samples.

On the data and test split of an earlier ``compare/paper_tables.py`` run (RUN/results.json and
its data folder), the site-trained rows (``gps_knn``, ``gps_mlp``) are trained on the first N
labelled samples of each scenario in time order (``BenchmarkConfig.site_samples``) and scored on
the same test samples; the run's own twin rows stand beside them at the N they use (the
zero-shot rows at N = 0, the calibrated rows at their calibration samples). Writes
OUT/data_efficiency.json and OUT/data_efficiency.png (DBA against N, log axis) and prints the
table; the crossover is the least N at which a site-trained row beats the best twin row on the
seen scenarios.

    .venv/bin/python compare/data_efficiency.py runs/paper --n 10 30 100 300 all \\
        --out runs/data-efficiency
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

#: The site-trained rows the curve trains.
LEARNED = ("gps_knn", "gps_mlp")

#: The twin rows taken from the run, with the labelled samples per scenario each uses: none,
#: the run's calibration draws of the scenario (``"calibration"``: the adaptations' M), or the
#: first samples of its calibration pool that ``meshtwin calibrate`` reads (``"site"``).
TWIN_ROWS = {
    "dt_mesh": "none",
    "dt_mesh_hedged": "none",
    "gps_los_track": "none",
    "dt_mesh_adapt_beams": "calibration",
    "gps_los_track_calsite": "site",
    "dt_mesh_calsite": "site",
}


def _n(text: str):
    if text == "all":
        return None
    v = int(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"N must be a positive integer or 'all', got {text!r}")
    return v


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("run", metavar="RUN", help="a compare/paper_tables.py run folder (results.json)")
    p.add_argument(
        "--n",
        nargs="+",
        type=_n,
        default=[10, 30, 100, 300, None],
        metavar="N",
        help="labelled samples per scenario (positive integers, or 'all'; default 10 30 100 300 "
        "all)",
    )
    p.add_argument("--out", required=True, help="output folder (data_efficiency.json and .png)")
    return p


def _seen_dba(data, cell: dict) -> float:
    """DBA pooled over the seen scenarios' test samples, from a row's per-scenario DBA."""
    seen = [s for s in data.scenarios if s.seen]
    n = {s.name: len(s.test) for s in seen}
    return sum(cell[name] * n[name] for name in n) / sum(n.values())


def curve(run: Path, ns, log=print) -> dict:
    """The curve's record (see the module docstring)."""
    from meshtwin.benchmark import BenchmarkConfig, prepare_data
    from meshtwin.benchmark.methods import MethodContext, get_method, run_method
    from meshtwin.benchmark.position_rows import scenario_training_keys
    from meshtwin.benchmark.scoring import score_method

    results = json.loads((run / "results.json").read_text(encoding="utf-8"))
    fields = {f.name for f in dataclasses.fields(BenchmarkConfig)}
    raw = {k: v for k, v in results["config"].items() if k in fields}
    raw = {k: tuple(v) if isinstance(v, list) else v for k, v in raw.items()}
    cfg = BenchmarkConfig(**(raw | {"methods": LEARNED}))
    data = prepare_data(cfg, run, log=log)
    seen = [s.name for s in data.scenarios if s.seen]
    rows, cache = [], {}  # the cache: the samples' features, the same for every N
    for n in ns:
        cfg_n = dataclasses.replace(cfg, site_samples=n)
        ctx = MethodContext(
            cfg_n, data, None, run, log=lambda _: None, wrap=lambda it, **_: it, cache=cache
        )
        used = {s: len(scenario_training_keys(data, s, n)) for s in seen}
        for name in LEARNED:
            t0 = time.perf_counter()
            cell = score_method(data, run_method(get_method(name), ctx))
            rows.append(
                {
                    "method": name,
                    "n": n,
                    "samples": used,
                    "dba_seen": _seen_dba(data, cell["dba"]),
                    "dba": cell["dba"],
                    "seconds": time.perf_counter() - t0,
                }
            )
            log(f"data efficiency: {name} N={n or 'all'}: seen DBA {rows[-1]['dba_seen']:.3f}")
    from meshtwin.benchmark.site_calibration import site_calibration_rows

    uses = {
        "none": dict.fromkeys(seen, 0),
        "calibration": {s: sum(1 for k in data.cal_keys if k[0] == s) for s in seen},
        "site": {
            s.name: len(site_calibration_rows(s.calib_pool)) for s in data.scenarios if s.seen
        },
    }
    twins = []
    for name, kind in TWIN_ROWS.items():
        if name in results["dba"]:
            samples = uses[kind]
            dba = _seen_dba(data, results["dba"][name])
            twins.append({"method": name, "samples": samples, "dba_seen": dba})
    best_twin = max((t["dba_seen"] for t in twins), default=None)
    crossover = None
    if best_twin is not None:
        beats = [r for r in rows if r["dba_seen"] > best_twin]
        if beats:
            first = min(beats, key=lambda r: sum(r["samples"].values()))
            crossover = {"method": first["method"], "samples": first["samples"]}
    return {"run": str(run), "learned": rows, "twins": twins, "crossover": crossover}


def _figure(record: dict, path: Path) -> None:
    from meshtwin._plot import pyplot, save_figure

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for name in LEARNED:
        pts = [r for r in record["learned"] if r["method"] == name]
        x = [sum(r["samples"].values()) / len(r["samples"]) for r in pts]
        ax.plot(x, [r["dba_seen"] for r in pts], "o-", label=name)
    for t in record["twins"]:
        n = sum(t["samples"].values()) / max(len(t["samples"]), 1)
        ax.axhline(t["dba_seen"], ls=":", lw=1)
        ax.annotate(f"{t['method']} (N={n:.0f})", (1, t["dba_seen"]), fontsize=7)
    ax.set_xscale("log")
    ax.set_xlabel("labelled samples per seen scenario, N")
    ax.set_ylabel("DBA, seen scenarios")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)


def main(argv=None) -> int:
    from meshtwin._io import atomic_write

    a = _parser().parse_args(argv)
    run = Path(a.run)
    if not (run / "results.json").is_file():
        print(f"data_efficiency: {run}: no results.json (not a paper_tables run)", file=sys.stderr)
        return 2
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    record = curve(run, a.n)
    with atomic_write(out / "data_efficiency.json") as fh:
        json.dump(record, fh, indent=1)
    _figure(record, out / "data_efficiency.png")
    print("| row | N per seen scenario | DBA, seen scenarios |")
    print("|---|---|---|")
    for r in record["twins"] + record["learned"]:
        n = sorted(set(r["samples"].values()))
        print(f"| {r['method']} | {'/'.join(map(str, n))} | {r['dba_seen']:.3f} |")
    print(f"crossover: {record['crossover']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
