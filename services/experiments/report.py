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


def _pm(x: list[float] | None, fmt: str) -> str:
    return "-" if x is None else f"{x[0]:{fmt}} ± {x[1]:{fmt}}"


def full_test3_markdown(cmp: dict[str, Any]) -> str:
    """The full-dynamics Test 3 block (``tdacm experiment compare --plant full``'s metrics.json):
    per law, mean ± std over the initial conditions of the time-integral RMSE and IAE of ||e_s||
    and e_f, peak and first-impact f_n, and the counts of diverged, separated and
    above-the-chain-limit runs."""
    rows = ["| law | vision RMSE t | vision IAE t | force RMSE t [N] | force IAE t [N s] "
            "| peak f_n [N] | first-impact f_n [N] | max ‖e_s‖ | diverged | separated "
            "| above chain limit |", "|---" * 11 + "|"]
    for c in CTRL:
        r = cmp["random_initial_conditions"].get(c)
        if r is None:
            continue
        rows.append(
            f"| {LABELS[c]} | {_pm(r['vision_rmse_time'], '.4f')} | "
            f"{_pm(r['vision_iae_time'], '.4f')} | {_pm(r['force_rmse_time_N'], '.3f')} | "
            f"{_pm(r['force_iae_time'], '.3f')} | {_pm(r['peak_contact_force_N'], '.3f')} | "
            f"{_pm(r['impact_peak_force_N'], '.3f')} | {_pm(r['e_s_norm_max'], '.3f')} | "
            f"{r['diverged']}/{r['n']} | {r['separated']}/{r['n']} | "
            f"{r['above_chain_limit']}/{r['n']} |")
    return "\n".join(rows)
