"""Output of the fidelity ladder (:mod:`meshtwin.benchmark.fidelity`): ``fidelity.json`` and the
Markdown table, rendered from the JSON record alone (so that a report can include a saved run).
"""

from __future__ import annotations

import json
from pathlib import Path

from meshtwin.benchmark.fidelity_inputs import CONDITIONS

__all__ = ["fidelity_markdown", "sample_records", "settings_record", "write_fidelity"]


def _cell(x, fmt: str) -> str:
    return "n/a" if x is None else format(x, fmt)


def fidelity_markdown(record: dict) -> str:
    """The ladder as a Markdown table, from a ``fidelity.json`` record (or :func:`run_ladder`'s
    output): one line per row, in ladder order; the condition columns give their sample counts.
    """
    samples = record.get("samples") or []
    counts = {
        "los": sum(not s["los_blocked"] for s in samples),
        "blocked": sum(bool(s["los_blocked"]) for s in samples),
        "in_view": sum(bool(s["in_view"]) for s in samples),
        "out_of_view": sum(not s["in_view"] for s in samples),
        "beyond_coverage": sum(bool(s["beyond_coverage"]) for s in samples),
    }
    labels = {
        "los": "LoS",
        "blocked": "blocked",
        "in_view": "in view",
        "out_of_view": "out of view",
        "beyond_coverage": "beyond coverage",
    }
    cond = [f"DBA {labels[c]}" + (f" (n={counts[c]})" if samples else "") for c in CONDITIONS]
    head = ["row", "n", "DBA", "top-1", "p50 top-1 loss dB", "p95 top-1 loss dB", *cond]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in record["rows"]:
        cells = [
            r["name"],
            str(r["n"]),
            _cell(r["dba"], ".3f"),
            _cell(r["top1"], ".3f"),
            _cell(r["p50_top1_db"], ".2f"),
            _cell(r["p95_top1_db"], ".2f"),
            *(_cell(r["dba_by_condition"].get(c), ".3f") for c in CONDITIONS),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_fidelity(record: dict, out: str | Path) -> tuple[Path, Path]:
    """Write ``out/fidelity.json`` and ``out/fidelity.md`` atomically; returns their paths."""
    from meshtwin._io import atomic_write

    out = Path(out)
    js, md = out / "fidelity.json", out / "fidelity.md"
    with atomic_write(js) as f:
        json.dump(record, f, indent=1, allow_nan=False)
    with atomic_write(md) as f:
        f.write(fidelity_markdown(record))
    return js, md


def settings_record(ctx, scenario_file, names, skipped) -> dict:
    """The ``settings`` record of a ladder run (``ctx``: its FidelityContext)."""
    sim = ctx.mesh_sim_config()
    mesh = {"max_depth": ctx.settings.max_depth, "samples_per_src": ctx.settings.samples_per_src}
    mesh.update(
        {k: getattr(sim.trace, k) for k in ("diffuse", "diffraction", "refraction", "seed")}
    )
    rec = {
        "data_dir": str(ctx.ds.root),
        "scenario": ctx.ds.site.name,
        "scenario_file": None if scenario_file is None else str(Path(scenario_file).resolve()),
        "dataset_samples": len(ctx.ds),
        "samples": int(ctx.rows.size),
        "sample_choice": "seeded" if ctx.settings.dataset_rows is None else "given rows",
        "seed": ctx.settings.seed,
        "noise": ctx.settings.noise,
        "mesh": mesh,
        "rows": list(names),
        "skipped": skipped,
        "in_view_rule": "true UE azimuth within site.hfov_deg / 2",
        "hfov_deg": ctx.ds.site.hfov_deg,
        "l2_span_deg": list(ctx.ds.site.l2_span_deg),
    }
    if ctx.scenario is not None:
        r = ctx.scenario.radio
        rec["generator_radio"] = {"max_depth": r.max_depth, "samples_per_src": r.samples_per_src}
    return rec


def sample_records(ctx, rows, conditions, rankings) -> list[dict]:
    """The ``samples`` records of a ladder run: per sample its conditions and each row's top 3."""
    from meshtwin.metrics import best_beam

    best = best_beam(ctx.ds.powers[rows])
    out = []
    for i, r in enumerate(rows):
        side = ctx.sidecars[int(r)]
        rec = {
            "row": int(r),
            "index": int(ctx.ds.index[r]),
            "seq_index": int(ctx.ds.seq_index[r]),
            "los_blocked": bool(side["los_blocked"]),
            "ue_azimuth_deg": float(conditions["ue_azimuth_deg"][i]),
            "in_view": bool(conditions["in_view"][i]),
            "beyond_coverage": bool(conditions["beyond_coverage"][i]),
            "measured_best_beam": int(best[i]),
            "top3": {name: [int(b) for b in rank[i, :3]] for name, rank in rankings.items()},
        }
        rec.update(ctx.notes.get(int(r), {}))
        out.append(rec)
    return out
