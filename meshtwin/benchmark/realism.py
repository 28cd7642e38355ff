"""How close a synthetic scenario is to the real DeepSense scenario it stands for, seen through
GPS-LoS (the method that needs no twin): its accuracy and power losses beside the paper's
real-data numbers, and the shares of the samples that make beam selection hard.

Each synthetic scenario stands for the real scenario of the same number (``synth31`` for
scenario 31, ...): the number fixes its role in the protocol (31 unseen, 32-34 seen) and the row
of the paper's tables it is compared with. Lighting does not enter GPS-LoS, so a day-time
``synth34`` still stands for the night-time real scenario 34; what matters here is geometry
(where the UE drives against the codebook and the camera), blockage and clutter.
"""

from __future__ import annotations

import numpy as np

from meshtwin.benchmark.conditions import dataset_conditions
from meshtwin.benchmark.protocol import PAPER_NUMBERS

__all__ = ["REAL_GPS_LOS", "realism_markdown", "scenario_realism"]

#: GPS-LoS on the real data [paper, Tables II and III]: L1 top-1/top-2 (pooled over 31-34) and
#: per scenario the L2 top-1 power loss at the 50th and 95th percentiles [dB].
REAL_GPS_LOS = {
    "l1": PAPER_NUMBERS["l1_accuracy"]["gps_los"],
    "l2_top1_loss_db": {
        s: {"p50": p50[0], "p95": p95[0]}
        for s, (p50, p95) in PAPER_NUMBERS["l2_power_loss_db"]["gps_los"].items()
    },
}


def scenario_realism(ds) -> dict:
    """GPS-LoS's scores and the hard-sample shares of one synthetic dataset (all its samples).

    Returns
    -------
    dict
        ``n``; ``gps_los``: ``l1_top1``, ``l1_top2``, ``l2_top1``, ``p50_top1_db``,
        ``p95_top1_db``; ``shares``: ``edge_best`` (best beam is the first or last),
        ``beyond_coverage`` (true UE azimuth outside the regular beams' steering span),
        ``out_of_view`` (outside the camera's half field of view), ``los_blocked``.
    """
    from meshtwin.baselines.gps_los import gps_los_ranking, ue_azimuth_deg
    from meshtwin.metrics import best_beam
    from meshtwin.tasks import evaluate_rankings

    site = ds.site
    fixes = np.stack([np.asarray(f).reshape(-1, 2)[-1] for f in ds.ue_latlon_deg])
    az_gps = ue_azimuth_deg(fixes, site.bs_latlon_deg, site.bs)
    scores = evaluate_rankings(
        gps_los_ranking(az_gps, site.l2),
        gps_los_ranking(az_gps, site.l1),
        ds.powers,
        site.l1.patterns,
        site.l2.patterns,
    )
    cond = dataset_conditions(ds, range(len(ds)))
    best = best_beam(ds.powers)
    return {
        "n": len(ds),
        "gps_los": {
            "l1_top1": scores["l1_top1"],
            "l1_top2": scores["l1_top2"],
            "l2_top1": scores["l2_top1"],
            "p50_top1_db": scores["l2_power_loss_db"]["p50"][0],
            "p95_top1_db": scores["l2_power_loss_db"]["p95"][0],
        },
        "shares": {
            "edge_best": float(np.mean((best == 0) | (best == site.l2.num_beams - 1))),
            "beyond_coverage": float(np.mean(cond["beyond_coverage"])),
            "out_of_view": float(np.mean(cond["out_of_view"])),
            "los_blocked": float(np.mean(cond["blocked"])),
        },
    }


def realism_markdown(rows: dict[str, dict], codebook: dict | None = None) -> str:
    """The realism table: per scenario, GPS-LoS on the synthetic data beside the real data, the
    hard-sample shares, and (optionally) the codebook's properties.

    Parameters
    ----------
    rows : dict of scenario name -> :func:`scenario_realism` output
    codebook : dict, optional
        :func:`meshtwin.beams.hardware.codebook_properties` of the scenarios' L2 codebook.
    """
    real = REAL_GPS_LOS
    head = (
        "| scenario | n | L1 top-1 (real) | L1 top-2 (real) | p50 top-1 loss dB (real) | "
        "p95 top-1 loss dB (real) | edge-best | beyond coverage | out of view | LoS blocked |"
    )
    lines = [head, "|" + "---|" * 10]
    pooled = {"n": 0, "l1_top1": 0.0, "l1_top2": 0.0}
    for name, r in rows.items():
        g, sh = r["gps_los"], r["shares"]
        num = "".join(c for c in name if c.isdigit())[-2:]
        ref = real["l2_top1_loss_db"].get(num, {"p50": float("nan"), "p95": float("nan")})
        lines.append(
            f"| {name} | {r['n']} | {g['l1_top1']:.3f} | {g['l1_top2']:.3f} | "
            f"{g['p50_top1_db']:.2f} ({ref['p50']:.2f}) | {g['p95_top1_db']:.2f} "
            f"({ref['p95']:.2f}) | {sh['edge_best']:.0%} | {sh['beyond_coverage']:.0%} | "
            f"{sh['out_of_view']:.0%} | {sh['los_blocked']:.0%} |"
        )
        pooled["n"] += r["n"]
        pooled["l1_top1"] += g["l1_top1"] * r["n"]
        pooled["l1_top2"] += g["l1_top2"] * r["n"]
    if pooled["n"]:
        lines.append(
            f"| pooled | {pooled['n']} | {pooled['l1_top1'] / pooled['n']:.3f} "
            f"({real['l1']['top1']:.3f}) | {pooled['l1_top2'] / pooled['n']:.3f} "
            f"({real['l1']['top2']:.3f}) | | | | | | |"
        )
    out = "\n".join(lines) + "\n"
    if codebook:
        h = codebook["hpbw_deg"]
        out += (
            f"\nL2 codebook: regular beams peak from {codebook['peak_azimuth_deg'][0]:.1f} to "
            f"{codebook['peak_azimuth_deg'][1]:.1f} deg, peak gains within "
            f"{codebook['peak_gain_spread_db']:.1f} dB, edge beams at "
            f"{codebook['edge_beam_peaks_db'][0]:.1f} / {codebook['edge_beam_peaks_db'][1]:.1f} "
            f"dB, half-power width {h['centre']:.1f} deg at the centre, up to {h['max']:.1f} deg.\n"
        )
    return out
