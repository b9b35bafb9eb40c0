"""Tuned-gains files of a tuning run (tdacm.control.gains.models.GainsFile): read one, and
build each law's file with its provenance from ``tdacm experiment tune``'s payload."""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path
from typing import Any

from tdacm.control.gains import GainsFile, Provenance, parse_gains_yaml
from tdacm.errors import ConfigError


def read_gains_file(path: Path) -> GainsFile:
    """A tuned-gains YAML file (tdacm.control.gains.models), or ConfigError saying why not."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"gains file {path}: {exc.strerror}") from None
    return parse_gains_yaml(text, str(path))


def gains_files(payload: dict[str, Any], results: dict[str, dict[str, Any]],
                date: str | None = None) -> dict[str, GainsFile]:
    """Each law's tuned-gains file of a tuning run (``payload``: the tuning.json of
    ``services.experiments.run``), with its provenance: the command that repeats the run, the
    date (UTC; None: today), the commit, the trials run and the costs, and the k_e_hat the law
    ran with on the full plant (``payload["k_e_hat"]``)."""
    day = date or time.strftime("%Y-%m-%d", time.gmtime())
    p = payload
    cmd = (f"tdacm experiment tune --plant {p['plant']} --budget {p['budget']} --seed {p['seed']}"
           f" --duration {p['scenario']['duration_s']} --batch {p['batch']} --n-startup "
           f"{p['n_startup']} --laws {','.join(results)}"
           + (f" --max-budget {p['max_budget']}" if p["max_budget"] is not None else "")
           + (" --projection" if p["projection"] else ""))
    k_e_hat = p.get("k_e_hat") or {}
    return {law: GainsFile(law=law, plant=p["plant"], k_e_hat=k_e_hat.get(law),
                           gains=r["best_gains"],
                           provenance=Provenance(
                               command=cmd, date=day, commit=_git_commit(),
                               procedure=f"{p['sampler']}, optuna {p['optuna']}",
                               budget=p["budget"], seed=p["seed"], trials=r["trials"],
                               best_cost=r["best_cost"], default_cost=r["default_cost"],
                               projection=p["projection"],
                               scenario=json.loads(json.dumps(p["scenario"]))))  # as in a file
            for law, r in results.items()}


def _git_commit() -> str:
    """The checkout's commit ('' outside a git checkout): the code the tuning ran."""
    try:
        r = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                           cwd=Path(__file__).parent, timeout=10, check=False)
    except (OSError, subprocess.TimeoutExpired):
        return ""
    return r.stdout.strip() if r.returncode == 0 else ""
