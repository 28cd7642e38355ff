"""Output of the fidelity ladder (:mod:`meshtwin.benchmark.fidelity`): ``fidelity.json`` and the
Markdown table, rendered from the JSON record alone (so that a report can include a saved run).
"""

from __future__ import annotations

import json
from pathlib import Path

from meshtwin.benchmark.fidelity_inputs import CONDITIONS

__all__ = ["fidelity_markdown", "write_fidelity"]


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
