"""The benchmark's tables (Markdown and CSV), figures and report from ``results.json``."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from meshtwin._io import atomic_write
from meshtwin.benchmark.methods import get_method, method_names
from meshtwin.benchmark.protocol import PAPER_NUMBERS

__all__ = ["format_tables", "results_markdown", "write_report"]


def _label(method: str) -> str:
    try:
        return get_method(method).label
    except ValueError:
        return method


def _pm(mean: float, std: float | None) -> str:
    return f"{mean:.3f}" if not std else f"{mean:.3f} ± {std:.3f}"


def _paper_scenario(name: str) -> str:
    return "".join(c for c in name if c.isdigit())[-2:]


def format_tables(results: dict) -> dict[str, tuple[list[str], list[list[str]]]]:
    """Table I (DBA), II (L1 accuracy) and III (L2 power loss) as (header, rows) of strings.

    Each table has our numbers and, in ``paper:`` rows, the paper's own numbers measured on the
    real DeepSense 6G scenarios 31-34.
    """
    scen = list(results["scenarios"])
    seen = {n: results["scenarios"][n]["seen"] for n in scen}
    t1_head = [
        "method",
        *[f"DBA {n} ({'seen' if seen[n] else 'unseen'})" for n in scen],
        "DBA overall",
    ]
    t1 = []
    for m in method_names():
        if m in results["dba"]:
            std = results.get("dba_std", {}).get(m, {})
            t1.append(
                [
                    _label(m),
                    *[_pm(results["dba"][m][n], std.get(n)) for n in scen],
                    _pm(results["dba"][m]["overall"], std.get("overall")),
                ]
            )
    for m, cell in PAPER_NUMBERS["dba"].items():
        t1.append(
            [
                f"paper: {_label(m)}",
                *[f"{cell.get(_paper_scenario(n), float('nan')):.3f}" for n in scen],
                f"{cell['overall']:.3f}",
            ]
        )
    t2_head = ["method", "L1 top-1", "L1 top-2"]
    t2 = []
    for m in method_names():
        if m in results["l1_accuracy"]:
            std = results.get("l1_accuracy_std", {}).get(m, {})
            a = results["l1_accuracy"][m]
            t2.append([_label(m), _pm(a["top1"], std.get("top1")), _pm(a["top2"], std.get("top2"))])
    for m, a in PAPER_NUMBERS["l1_accuracy"].items():
        t2.append([f"paper: {_label(m)}", f"{a['top1']:.3f}", f"{a['top2']:.3f}"])
    t3_head = [
        "scenario",
        "method",
        "p50 top-1",
        "p50 top-2",
        "p50 top-3",
        "p95 top-1",
        "p95 top-2",
        "p95 top-3",
    ]
    t3 = []
    for n in scen:
        for m in method_names():
            if m in results["l2_power_loss_db"]:
                c = results["l2_power_loss_db"][m][n]
                t3.append([n, _label(m), *[f"{x:.2f}" for x in c["p50"] + c["p95"]]])
        for m, cells in PAPER_NUMBERS["l2_power_loss_db"].items():
            p50, p95 = (
                cells[_paper_scenario(n)] if _paper_scenario(n) in cells else ([np.nan] * 3,) * 2
            )
            t3.append([n, f"paper: {_label(m)}", *[f"{x:.2f}" for x in list(p50) + list(p95)]])
    return {
        "table1_dba": (t1_head, t1),
        "table2_l1_accuracy": (t2_head, t2),
        "table3_l2_power_loss_db": (t3_head, t3),
    }


def _markdown(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _bar_chart(results: dict, path: Path) -> None:
    from meshtwin._plot import pyplot, save_figure

    plt = pyplot()
    methods = [m for m in method_names() if m in results["dba"]]
    scen = [*results["scenarios"], "overall"]
    fig, ax = plt.subplots(figsize=(8, 3.4), dpi=120)
    width = 0.8 / len(methods)
    for k, m in enumerate(methods):
        vals = [results["dba"][m][s] for s in scen]
        err = [results.get("dba_std", {}).get(m, {}).get(s, 0.0) for s in scen]
        ax.bar(np.arange(len(scen)) + k * width, vals, width, yerr=err, label=_label(m))
    ax.set_xticks(np.arange(len(scen)) + 0.4 - width / 2, scen)
    ax.set_ylabel("DBA")
    ax.set_ylim(0, 1)
    ax.legend(fontsize=7, ncol=4)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path)


_TITLES = {
    "table1_dba": "Table I: DBA per scenario and overall (pooled)",
    "table2_l1_accuracy": "Table II: L1 prediction accuracy",
    "table3_l2_power_loss_db": "Table III: L2 power loss [dB], 50th and 95th percentiles",
}


def _run_summary(results: dict) -> list[str]:
    """Paragraphs that say what was run: scenarios, sizes, machine, wall time."""
    scen = results["scenarios"]
    parts = [
        "Scenarios: "
        + ", ".join(
            f"{n} ({'seen' if v['seen'] else 'unseen'}, {v['n_test']} test samples)"
            for n, v in scen.items()
        )
        + "."
    ]
    cfg = results.get("config", {})
    if cfg:
        size = cfg.get("image_size")
        parts.append(
            f"Samples per scenario: {cfg.get('samples_per_scenario') or 'as in each scenario file'}"
            f", images {'x'.join(map(str, size)) if size else 'at the scenario size'}, "
            f"calibration {sum(results.get('calibration', {}).values())} samples "
            f"({results.get('calibration', {})}), {cfg.get('seeds')} seeds, twins from "
            f"`{cfg.get('perception')}"
            f"{':' + cfg['noise'] if cfg.get('perception') == 'noisy' else ''}` perception, "
            f"mesh mode at depth {cfg.get('mesh_max_depth')} with "
            f"{cfg.get('mesh_samples_per_src')} rays per UE."
        )
    machine = results.get("machine")
    if machine:
        parts.append(f"Machine: {machine}.")
    t = results.get("timings_s", {})
    if t:
        parts.append(
            f"Wall time {t.get('total', 0):.0f} s (data {t.get('data', 0):.0f} s, twins "
            f"and simulation {t.get('twins_and_simulation', 0):.0f} s, methods "
            f"{t.get('methods', 0):.0f} s)."
        )
    fb = results.get("fallbacks", {})
    if any(fb.values()):
        parts.append(f"Mesh-mode fallbacks to the point profile: {fb}.")
    parts.append(
        "Rows marked `paper:` are the paper's numbers, measured on the real DeepSense 6G "
        "data (scenarios 31-34), not on this synthetic benchmark. The end-to-end network "
        "starts from random weights (no pretrained weights can be downloaded here)."
    )
    return parts


def results_markdown(results: dict, heading_level: int = 2, figures: tuple[str, ...] = ()) -> str:
    """A run's summary, Tables I-III and time per test sample as Markdown.

    Parameters
    ----------
    results : dict
        A validated ``results.json``.
    heading_level : int
        Level of the section headings (``2`` -> ``##``).
    figures : tuple of str
        Image paths (relative to the Markdown file) listed in a Figures section.
    """
    h = "#" * heading_level
    parts = _run_summary(results)
    for key, (header, rows) in format_tables(results).items():
        parts += [f"{h} {_TITLES[key]}", _markdown(header, rows)]
    if figures:
        parts.append(f"{h} Figures")
        parts += [f"![{Path(f).stem}]({f})" for f in figures]
    by_cond = results.get("dba_by_condition")
    if by_cond:
        conds = ("los", "blocked", "in_view", "out_of_view", "beyond_coverage")
        rows = [
            [_label(m), *("n/a" if c.get(k) is None else f"{c[k]:.3f}" for k in conds)]
            for m, c in by_cond.items()
        ]
        head = ["method", "LoS", "LoS blocked", "UE in view", "UE out of view", "beyond coverage"]
        parts += [
            f"{h} DBA by condition (all test samples)",
            "Line of sight from the ground truth; view and coverage from the UE's true azimuth "
            "against half the camera's field of view and the regular beams' steering span.",
            _markdown(head, rows),
        ]
    if results.get("realism"):
        from meshtwin.benchmark.realism import realism_markdown

        parts += [
            f"{h} Realism: GPS-LoS on these scenarios beside the real data",
            "GPS-LoS over every sample of each scenario (not only the test split); in "
            "parentheses the paper's numbers on the real scenario of the same number. Shares: "
            "best beam on an edge beam, UE beyond the codebook's steering span, UE outside the "
            "camera's half field of view, line of sight blocked.",
            realism_markdown(results["realism"], results.get("codebook")).strip(),
        ]
    secs = results.get("method_seconds_per_test_sample", {})
    if secs:
        rows = [[_label(m), f"{v:.4f}"] for m, v in secs.items()]
        parts += [f"{h} Time per test sample", _markdown(["method", "seconds"], rows)]
    return "\n\n".join(parts) + "\n"


def write_report(results: dict, out: str | Path) -> Path:
    """Write the tables (``*.md``, ``*.csv``), ``dba.png`` and ``report.md`` into ``out``."""
    out = Path(out)
    for key, (header, rows) in format_tables(results).items():
        with atomic_write(out / f"{key}.md") as f:
            f.write(_markdown(header, rows) + "\n")
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(header)
        w.writerows(rows)
        with atomic_write(out / f"{key}.csv") as f:
            f.write(buf.getvalue())
    _bar_chart(results, out / "dba.png")
    names = ("dba.png", "explain.png", "view/top.png", "view/side.png", "view/camera.png")
    figures = tuple(f for f in names if (out / f).is_file())
    with atomic_write(out / "report.md") as f:
        f.write("# meshtwin benchmark report\n\n" + results_markdown(results, 2, figures))
    return out / "report.md"
