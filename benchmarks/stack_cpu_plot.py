"""The chart of benchmarks/stack_cpu.py (``--png``): kept apart so that the benchmark's module
stays within the size rule, and matplotlib is imported only when a chart is asked for."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def plot(res: dict[str, Any], path: Path) -> None:
    """Two bar charts of the result of stack_cpu.measure: CPU (% of one core) per service with
    its message rate, and CPU per message (us)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    svc = sorted(res["services"].items(), key=lambda kv: -kv[1]["cpu_pct"])
    names = [n for n, _ in svc]
    cpu = [s["cpu_pct"] for _, s in svc]
    us = [s["cpu_us_per_msg"] or 0.0 for _, s in svc]
    rate = [None if s["in_per_s"] is None else s["in_per_s"] + s["out_per_s"] for _, s in svc]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(max(7.0, 0.6 * len(names) + 2), 7), sharex=True)
    a1.bar(names, cpu, color="tab:blue")
    for x, (c, r) in enumerate(zip(cpu, rate, strict=True)):
        a1.text(x, c, f"{c:.0f}\n" + ("no health" if r is None else f"{r:.0f}/s"), ha="center",
                va="bottom", fontsize=7)
    tot = res["totals"]["cpu_pct"]
    a1.set_ylabel("CPU % of one core\n(bar labels: %, messages in + out per s)")
    ttl = f"{res['stack']}: {tot:.0f} % in total over {res['window_s']:.0f} s"
    if "onboard" in res["groups"]:
        ttl += f" (onboard set {res['groups']['onboard']['cpu_pct']:.0f} %)"
    a1.set_title(ttl + f"; rest of host {res['host']['others_pct']:.0f} %", fontsize=9)
    a1.margins(y=0.2)
    a2.bar(names, us, color="tab:orange")
    a2.set_ylabel("CPU µs per message (in + out)")
    loop = res.get("loop") or {}
    if loop.get("loop_delay_ms") is not None:
        a2.set_title(f"loop delay (wrench sensed to command acting) {loop['loop_delay_ms']:.0f} ms "
                     "median", fontsize=9)
    plt.setp(a2.get_xticklabels(), rotation=40, ha="right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
