"""Markdown tables of an experiment's metrics.json (used for docs/control.md)."""

from __future__ import annotations

from typing import Any

from services.experiments.run import LABELS, PAPER_TABLE

CTRL = ("pd_pi", "cismc", "proposed")


def test3_markdown(cmp: dict[str, Any], variant: str = "printed") -> str:
    rows = ["| channel | controller | RMSE (ours t / s) [paper] | STD [paper] | ITAE s-sum [paper] "
            "| IAE s-sum [paper] | ITAE t / IAE t |", "|---|---|---|---|---|---|---|"]
    for key in ("vision", "force"):
        for c in CTRL:
            r = cmp["test3"][variant][c][key]
            t, s, p = r["time"], r["samples"], PAPER_TABLE[key][c]
            name = {"pd_pi": "PD" if key == "vision" else "PI"}.get(c, LABELS[c])
            rows.append(
                f"| {key} | {name} | {t['RMSE']:.4g} / {s['RMSE']:.4g} [{p['RMSE']}] | "
                f"{s['STD']:.4g} [{p['STD']}] | {s['ITAE']:.4g} [{p['ITAE']}] | "
                f"{s['IAE']:.4g} [{p['IAE']}] | {t['ITAE']:.3g} / {t['IAE']:.3g} |")
    return "\n".join(rows)


def robustness_markdown(cmp: dict[str, Any]) -> str:
    rows = ["| scenario | " + " | ".join(f"{LABELS[c]} vision / force [N] / peak [N]" for c in CTRL)
            + " |", "|---" * (len(CTRL) + 1) + "|"]
    for key, r in cmp.get("robustness", {}).items():
        cells = []
        for c in CTRL:
            x = r[c]
            tag = " (diverged)" if x["diverged"] else ""
            cells.append(f"{x['vision']['time']['RMSE']:.4f} / {x['force']['time']['RMSE']:.3f} / "
                         f"{x['peak_contact_force_N']:.2f}{tag}")
        rows.append(f"| {key} | " + " | ".join(cells) + " |")
    ric = cmp.get("random_initial_conditions")
    if ric:
        cells = []
        for c in CTRL:
            x = ric[c]
            cells.append(f"{x['vision_rmse_time'][0]:.4f} ± {x['vision_rmse_time'][1]:.4f} / "
                         f"{x['force_rmse_time_N'][0]:.3f} ± {x['force_rmse_time_N'][1]:.3f} / "
                         f"{x['peak_force_N'][0]:.2f} ± {x['peak_force_N'][1]:.2f}"
                         + (f" ({x['diverged']} diverged)" if x["diverged"] else ""))
        rows.append(f"| {ric[CTRL[0]]['n']} random ICs (mean ± std) | " + " | ".join(cells) + " |")
    return "\n".join(rows)
