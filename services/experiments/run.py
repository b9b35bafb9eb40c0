"""Drivers of ``tdacm experiment ...``: run the pure scenarios of :mod:`tdacm.experiments`,
write metrics.json, figures and an MCAP log, and show progress with tqdm."""

from __future__ import annotations

import json
import logging
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from services.experiments.gains_io import gains_files, read_gains_file
from tdacm import metrics as met
from tdacm.control.gains import GainsFile, dump_gains_yaml, packaged_gains_path
from tdacm.control.linalg import DampingParams
from tdacm.errors import ConfigError
from tdacm.experiments import scenarios as scn
from tdacm.experiments import tune as tun
from tdacm.experiments.runner import Scenario, Trace, reference_for, run

log = logging.getLogger(__name__)


PAPER_TABLE: dict[str, dict[str, dict[str, float]]] = {
    "vision": {
        "pd_pi": {"RMSE": 0.12, "STD": 0.07, "ITAE": 3.43, "IAE": 1.67},
        "cismc": {"RMSE": 0.67, "STD": 0.66, "ITAE": 35.32, "IAE": 68.26},
        "proposed": {"RMSE": 0.06, "STD": 0.05, "ITAE": 16.48, "IAE": 11.60},
    },
    "force": {
        "pd_pi": {"RMSE": 4.49, "STD": 4.50, "ITAE": 10.87, "IAE": 16.09},
        "cismc": {"RMSE": 2.34, "STD": 2.33, "ITAE": 27.35, "IAE": 131.6},
        "proposed": {"RMSE": 1.39, "STD": 1.39, "ITAE": 24.77, "IAE": 74.82},
    },
}
"""tab:comparison as printed (Test 3, 5 s)."""

LABELS = {"pd_pi": "PD/PI", "cismc": "CISMC", "proposed": "Proposed"}


def load_gains(path: Path | None = None) -> tuple[dict[str, dict[str, float]], str]:
    """Tuned gains per law (and where they came from): the shipped ideal-plant files
    (tdacm/control/gains/<law>_ideal.yaml) or, with ``path``, a tuning run's tuned_gains.json
    or a folder of ``<law>_<plant>.yaml`` files (a run's ``out``)."""
    if path is not None and path.suffix == ".json":
        data = json.loads(path.read_text())
        return {k: v["best_gains"] for k, v in data["controllers"].items()}, str(path)
    gains = {f.law: dict(f.gains) for f in _gains_files_in(path)}
    return gains, str(path) if path is not None else "tdacm/control/gains/*_ideal.yaml"


def tuning_record(path: Path | None = None) -> dict[str, Any]:
    """How the gains :func:`load_gains` reads were tuned: a run's tuned_gains.json as it is,
    or each gains file's provenance by law."""
    if path is not None and path.suffix == ".json":
        return dict(json.loads(path.read_text()))
    return {f.law: f.provenance.model_dump(mode="json") for f in _gains_files_in(path)}


def _gains_files_in(path: Path | None) -> list[GainsFile]:
    files = ([packaged_gains_path(law, "ideal") for law in scn.CONTROLLERS] if path is None
             else sorted(path.glob("*_*.yaml")))
    if not files:
        raise ConfigError(f"no <law>_<plant>.yaml gains files in {path}")
    return [read_gains_file(p) for p in files]


def _bar(total: int, desc: str) -> tqdm:
    return tqdm(total=total, desc=desc, unit="step", leave=False, mininterval=0.5)


PLANTS = ("ideal", "kinematic", "full")
"""ideal: the rigid camera + probe velocity plant (tdacm.experiments.plant); kinematic and full:
the sim service's UAV + GVS arm model (tdacm.experiments.compliant)."""


def simulate(name: str, gains: dict[str, float], sc: Scenario, projection: bool,
             desc: str = "", sign: str = "lyapunov", plant: str = "ideal",
             strains: tuple[str, ...] | None = None,
             damping: DampingParams | None = None) -> Trace:
    """One run of controller ``name`` on ``plant``; ``strains``, ``damping``: the model plants'
    commanded strains and J_t damping (``tdacm.experiments.compliant.run_model``)."""
    if plant not in PLANTS:
        raise ValueError(f"plant must be one of {PLANTS}, got {plant!r}")
    c = scn.make_controller(name, gains, projection=projection, k_e_hat=sc.k_e_hat,
                            adaptation_sign=sign, closing_speed_max=sc.closing_speed_max,
                            delay_compensation_s=sc.delay_compensation, damping=damping)
    ref = reference_for(sc)
    with _bar(ref.t.size, desc or f"{sc.name} {name}") as bar:
        last = [0]

        def progress(k: int, K: int) -> None:
            bar.update(k - last[0])
            last[0] = k

        if plant == "ideal":
            return run(c, sc, ref, progress)
        from tdacm.experiments.compliant import run_model

        return run_model(c, sc, progress=progress, dynamics=plant, strains=strains)


def _write(out: Path, payload: dict[str, Any]) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    p = out / "metrics.json"
    p.write_text(json.dumps(payload, indent=2, default=float))
    return p


def _artifacts(out: Path, traces: dict[str, Trace], prefix: str, law: str, figures: bool,
               mcap: bool) -> dict[str, Any]:
    files: dict[str, Any] = {}
    if figures:
        from services.experiments.figures import all_figures

        files["figures"] = all_figures(traces, out, prefix)
    if mcap:
        from services.experiments.mcap_log import write_trace

        files["mcap"] = write_trace(out / f"{prefix}.mcap", traces, law).name
    return files


def experiment_square(out: Path, duration: float = 25.0, law: str = "proposed",
                      projection: bool = True, figures: bool = True, mcap: bool = True,
                      gains_file: Path | None = None, plant: str = "ideal",
                      feature_rate: float | None = None, feature_latency: float = 0.0,
                      command_delay: float = 0.0, closing_speed_max: float = 0.0,
                      delay_compensation: float = 0.0,
                      cases: tuple[str, ...] = tuple(scn.TEST1_CASES),
                      command_delay_schedule: tuple[tuple[float, float], ...] = (),
                      law_steps: tuple[float, ...] = ()
                      ) -> dict[str, Any]:
    """Test 1: two initial conditions, square image trajectory, 2.5 N then 0.5 N after 17 s;
    on ``plant`` (PLANTS), features at ``feature_rate`` Hz (None: every 1 ms step) delivered
    ``feature_latency`` s after capture, commands reaching the plant ``command_delay`` s late
    (or as ``command_delay_schedule`` says, ((t0 s, delay s), ...)), the force channel
    compensating ``delay_compensation`` s of it (0: the law as printed), the law stepping at
    ``law_steps`` (s; empty: every step; ``Scenario.law_steps``, model plants only)."""
    gains, source = load_gains(gains_file)
    traces, res = {}, {}
    t_sw = min(17.0, 0.68 * duration)
    for case in cases:
        sc = replace(scn.test1(case, duration), force_switch_time=t_sw,
                     feature_rate=feature_rate, feature_latency=feature_latency,
                     command_delay=command_delay, closing_speed_max=closing_speed_max,
                     delay_compensation=delay_compensation,
                     command_delay_schedule=tuple(command_delay_schedule),
                     law_steps=tuple(law_steps))
        tr = simulate(law, gains[law], sc, projection, plant=plant)
        traces[case] = tr
        res[case] = {
            **scn.summarize(tr),
            "steady_before_switch": scn.steady_state(tr, t_sw - 2.0, t_sw),
            "steady_after_switch": scn.steady_state(tr, duration - 2.0, duration + 1.0),
        }
    payload = {"experiment": "square", "law": law, "projection": projection, "plant": plant,
               "feature_rate_hz": feature_rate, "feature_latency_s": feature_latency,
               "command_delay_s": command_delay,
               "command_delay_schedule_s": [list(p) for p in command_delay_schedule],
               "law_steps": len(law_steps),
               "closing_speed_max": closing_speed_max,
               "delay_compensation_s": delay_compensation,
               "gains": gains[law], "gains_source": source, "duration_s": duration,
               "force_switch_s": t_sw, "results": res,
               "files": _artifacts(out, traces, "square", law, figures, mcap)}
    _write(out, payload)
    return payload


def experiment_twin(out: Path, loop_delay_s: float, closing_speed_max: float,
                    duration: float = 25.0, delay_compensation: float = 0.0,
                    feature_latency_s: float = 0.05,
                    loop_delay_schedule: tuple[tuple[float, float], ...] = (),
                    law_steps: tuple[float, ...] = ()) -> dict[str, Any]:
    """The in-process twin of ``deploy/sim.yaml``: Test 1 case 1 on the kinematic model with
    what the stack adds to the loop, 30 Hz features (rendered, JPEG, LSD) ``feature_latency_s``
    late (``score.feature_latency_ms`` of its log; 50 ms is typical), the law stepping where
    the stack's did (``law_steps``, ``score.law_steps_s``; empty: every 1 ms step), commands
    ``loop_delay_s`` late (the force loop's lag, ``score.force_loop_delay_ms``) or, given
    ``loop_delay_schedule`` ((t0 s, delay s), ...; ``score.delay_schedule_s``), as late as the
    log shows per window, and the controller service's ``closing_speed_max`` and
    ``delay_compensation_s``. Same payload as :func:`experiment_square`.

    The measured lag counts the plant step a command acts in (the force it moves is sampled
    after that step), so the twin's dead time is the lag less that step
    (:data:`TWIN_LAG_STEP_S`): given the lag itself, the twin's own loop measured the same way
    lagged one step more than the stack's (docs/control.md, section 10)."""
    def dead(lag_s: float) -> float:
        return max(lag_s - TWIN_LAG_STEP_S, 0.0)

    return experiment_square(out, duration, figures=False, mcap=False, plant="kinematic",
                             feature_rate=30.0, feature_latency=feature_latency_s,
                             command_delay=dead(loop_delay_s),
                             closing_speed_max=closing_speed_max,
                             delay_compensation=delay_compensation, cases=("case1",),
                             command_delay_schedule=tuple((t, dead(d))
                                                          for t, d in loop_delay_schedule),
                             law_steps=law_steps)


TWIN_LAG_STEP_S = 1e-3
"""s: the plant step (``Scenario.dt``) in the lags of ``score``: the same measure on the twin's
own commands gives its dead time + 1 ms (10.5 ms -> 12, 7 -> 8)."""


def experiment_infinity(out: Path, duration: float = 25.0, law: str = "proposed",
                        projection: bool = True, figures: bool = True, mcap: bool = True,
                        gains_file: Path | None = None) -> dict[str, Any]:
    """Test 2: infinity-shaped camera path, f_dn = 2.5 (1 + sin(12.5 t / 2 pi)) N."""
    gains, source = load_gains(gains_file)
    tr = simulate(law, gains[law], scn.test2(duration), projection)
    payload = {"experiment": "infinity", "law": law, "projection": projection,
               "gains": gains[law], "gains_source": source, "duration_s": duration,
               "results": scn.summarize(tr),
               "files": _artifacts(out, {"test2": tr}, "infinity", law, figures, mcap)}
    _write(out, payload)
    return payload


def experiment_tune(out: Path, budget: int = 60, seed: int = 0, duration: float = 3.0,
                    projection: bool = False, install: bool = False,
                    plant: str = "ideal", workers: int = 1, dask: str | None = None,
                    batch: int = 4, max_budget: int | None = None,
                    laws: tuple[str, ...] = scn.CONTROLLERS,
                    n_startup: int = 8) -> dict[str, Any]:
    """Tune every controller with the same budget, cost and scenario (an Optuna study each,
    :func:`tdacm.experiments.tune.tune`); write tuning.json, tuned_gains.json (what
    :func:`load_gains` reads), a ``<law>_<plant>.yaml`` gains file per law (what the
    controller's ``gains_file`` loads; :func:`gains_files`) and the convergence curves
    (convergence.json, convergence.png) in ``out``. ``plant``: 'ideal', or 'full' (the
    full-dynamics tuning scenario on the UAV + compliant arm + tendon motors, the law option
    on). Trials run ``batch`` at a time on a pool of ``workers`` processes, or on the Dask
    scheduler at ``dask``; the result is the same on either. The laws run side by side
    (:func:`tdacm.experiments.tune.tune_many`), and the files are rewritten after every round.
    ``install``: also over the shipped files, tdacm/control/gains/<law>_<plant>.yaml (the
    ideal plant's are the controller service's ``gains_preset`` 'tuned')."""
    import optuna

    from services.experiments.parallel import engine

    unknown = set(laws) - set(scn.CONTROLLERS)
    if unknown or not laws:
        raise ValueError(f"laws must be among {scn.CONTROLLERS}, got {laws}")
    optuna.logging.set_verbosity(optuna.logging.WARNING)  # our own per-trial log instead
    sc = tun.default_scenario(plant, duration)
    results: dict[str, dict[str, Any]] = {}

    def payload_for(res: dict[str, dict[str, Any]]) -> dict[str, Any]:
        return _tuning_payload(sc, budget, max_budget, seed, batch, n_startup, projection,
                               plant, res)

    t0 = time.monotonic()
    best: dict[str, float] = {}

    def progress(name: str, i: int, J: float) -> None:
        best[name] = min(best.get(name, float("inf")), J)
        log.info("tune %s trial %d: cost %.4g, best %.4g (%.0f s)", name, i, J, best[name],
                 time.monotonic() - t0)

    def snapshot(res: dict[str, tun.TuneResult]) -> None:
        # every round: a stopped run keeps all laws at the same number of trials
        _write_tuning(out, payload_for({k: r.as_dict() for k, r in res.items()}), False)

    with engine(workers, dask) as map_fn:
        final = tun.tune_many(laws, budget, seed, sc, projection, plant, batch, map_fn,
                              max_budget, n_startup, progress, snapshot)
    for name, r in final.items():
        results[name] = r.as_dict()
        cv = r.convergence
        log.warning("tuned %s: cost %.4g (hand gains %.4g) in %d trials; 2 %% rule %s "
                    "(best moved %.2f %% over trials %d-%d)", name, r.best_cost,
                    r.default_cost, len(r.history), "met" if cv["met"] else "NOT met",
                    100.0 * cv["moved"], cv["from_trial"] + 1, cv["n"])
    return _write_tuning(out, payload_for(results), install)


def _tuning_payload(sc: Scenario, budget: int, max_budget: int | None, seed: int, batch: int,
                    n_startup: int, projection: bool, plant: str,
                    results: dict[str, dict[str, Any]]) -> dict[str, Any]:
    return {
        "procedure": tun.__doc__, "budget": budget, "max_budget": max_budget, "seed": seed,
        "batch": batch, "n_startup": n_startup,
        "sampler": "optuna TPESampler(multivariate, constant_liar)",
        "optuna": _optuna_version(), "projection": projection, "plant": plant,
        "scenario": {"name": sc.name, "reference": sc.reference, "duration_s": sc.duration,
                     "p0_offset": sc.p0_offset, "rotvec0": sc.rotvec0,
                     "force_levels_N": sc.force_levels,
                     "feature_rate_hz": sc.feature_rate, "feature_latency_s": sc.feature_latency,
                     "actuator_tau_s": sc.plant.actuator_tau, "command_delay_s": sc.command_delay,
                     "force_noise_N": sc.force_noise},
        "spaces": tun.spaces(plant), "controllers": results,
        "k_e_hat": {name: tun.tuning_k_e_hat(name, plant) for name in results},
    }


def _write_tuning(out: Path, payload: dict[str, Any], install: bool) -> dict[str, Any]:
    plant, results = payload["plant"], payload["controllers"]
    out.mkdir(parents=True, exist_ok=True)
    (out / "tuning.json").write_text(json.dumps(payload, indent=2))
    slim = {**payload, "controllers": {k: {kk: v[kk] for kk in ("best_gains", "best_cost",
                                                                "default_cost", "budget",
                                                                "trials", "convergence")}
                                       for k, v in results.items()}}
    (out / "tuned_gains.json").write_text(json.dumps(slim, indent=2))
    write_convergence(out, payload)
    for law, f in gains_files(payload, results).items():
        text = dump_gains_yaml(f)
        (out / f"{law}_{plant}.yaml").write_text(text)
        if install:  # the shipped file the controller service loads (gains_preset tuned)
            packaged_gains_path(law, plant).write_text(text)
    _write(out, {"experiment": "tune", **slim})
    return payload


def _optuna_version() -> str:
    import optuna

    return str(optuna.__version__)  # the study's results are reproducible with this one


def write_convergence(out: Path, payload: dict[str, Any]) -> tuple[Path, Path]:
    """convergence.json (per law: cost and best-so-far cost per trial, the stopping rule) and
    convergence.png (best-so-far cost against trial, log scale, the rule's window shaded)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves = {k: {"cost": [h["cost"] for h in v["history"]], "best_so_far": v["best_so_far"],
                  "convergence": v["convergence"]}
              for k, v in payload["controllers"].items()}
    pj = out / "convergence.json"
    pj.write_text(json.dumps({"plant": payload["plant"], "seed": payload["seed"],
                              "budget": payload["budget"], "batch": payload["batch"],
                              "rule": f"best cost moved <= {100 * tun.CONVERGENCE_TOL:g} % over "
                                      "the last third of the trials", "laws": curves},
                             indent=1))
    fig, ax = plt.subplots(figsize=(7.0, 4.2))
    for k, v in curves.items():
        n = len(v["best_so_far"])
        cv = v["convergence"]
        i = np.arange(1, n + 1)
        line, = ax.plot(i, v["best_so_far"], lw=1.8,
                        label=f"{LABELS.get(k, k)}: {v['best_so_far'][-1]:.4g} "
                              f"({'met' if cv['met'] else 'not met'}, "
                              f"{100 * cv['moved']:.1f} %)")
        ax.scatter(i, v["cost"], s=6, color=line.get_color(), alpha=0.35)
        ax.axvline(cv["from_trial"] + 0.5, color=line.get_color(), ls=":", lw=0.8)
    ax.set_yscale("log")
    ax.set_xlabel("trial")
    ax.set_ylabel("tuning cost (best so far; dots: each trial)")
    ax.set_title(f"Equal tuning, {payload['plant']} plant, seed {payload['seed']}: "
                 "the 2 % rule over the last third (dotted)", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    pp = out / "convergence.png"
    fig.savefig(pp, dpi=120)
    plt.close(fig)
    return pj, pp


def _row(summary: dict[str, Any]) -> dict[str, Any]:
    m = summary["metrics"]
    return {
        "vision": {c: m["vision_norm"][c] for c in ("samples", "time")},
        "vision_elementwise": {c: m["vision_elementwise"][c] for c in ("samples", "time")},
        "force": {c: m["force"][c] for c in ("samples", "time")},
        "peak_contact_force_N": summary["peak_contact_force_N"],
        "impact_peak_force_N": summary["impact_peak_force_N"],
        "impact_overshoot_N": summary["impact_overshoot_N"],
        "first_contact_s": summary["first_contact_s"],
        "control_effort": summary["control_effort"],
        "diverged": summary["diverged"],
    }


def paper_consistency(duration: float = 5.0) -> dict[str, dict[str, dict[str, bool]]]:
    """Which relations the paper's numbers satisfy (time integrals need all three)."""
    return {
        ch: {c: met.paper_relations(met.ErrorMetrics(**v), duration) for c, v in rows.items()}
        for ch, rows in PAPER_TABLE.items()
    }


def format_table(test3: dict[str, dict[str, Any]], conv: str) -> str:
    lines = [f"Test 3 (5 s) -- ours: {conv} convention on ||e_s|| and e_f; paper in brackets",
             f"{'':8}{'':10}{'RMSE':>18}{'STD':>18}{'ITAE':>20}{'IAE':>20}"]
    for ch, key in (("Vision", "vision"), ("Force", "force")):
        for name in scn.CONTROLLERS:
            m, p = test3[name][key][conv], PAPER_TABLE[key][name]
            label = LABELS[name] if not (key == "force" and name == "pd_pi") else "PI"
            label = "PD" if (key == "vision" and name == "pd_pi") else label
            cells = "".join(f"{m[k]:>10.4g} [{p[k]:>6.4g}]" for k in ("RMSE", "STD"))
            cells += "".join(f"{m[k]:>11.4g} [{p[k]:>6.4g}]" for k in ("ITAE", "IAE"))
            lines.append(f"{ch:8}{label:10}{cells}")
    return "\n".join(lines)


def experiment_compare(out: Path, robustness: bool = True, n_random: int = 20,
                       figures: bool = True, mcap: bool = True, gains_file: Path | None = None,
                       duration: float = 5.0) -> dict[str, Any]:
    """Test 3 for the three equally tuned controllers, printed law and projection variant,
    plus the robustness scenarios and random initial conditions (projection variant)."""
    gains, source = load_gains(gains_file)
    tuning = tuning_record(gains_file)
    base = replace(scn.test3(), duration=duration)
    test3: dict[str, dict[str, Any]] = {"printed": {}, "projection": {}}
    traces: dict[str, Trace] = {}
    for variant, proj in (("printed", False), ("projection", True)):
        for name in scn.CONTROLLERS:
            tr = simulate(name, gains[name], base, proj, f"test3 {variant} {name}")
            test3[variant][name] = _row(scn.summarize(tr))
            if variant == "printed":
                traces[name] = tr
    sign_check = _row(scn.summarize(simulate("proposed", gains["proposed"], base, False,
                                             "test3 printed-sign proposed", sign="printed")))
    payload: dict[str, Any] = {
        "experiment": "compare", "duration_s": duration, "gains": gains, "gains_source": source,
        "tuning": tuning, "paper_table": PAPER_TABLE, "paper_consistency": paper_consistency(),
        "test3": test3, "proposed_with_printed_adaptation_sign": sign_check,
    }
    if robustness:
        rob: dict[str, dict[str, Any]] = {}
        for key, sc in scn.robustness_scenarios(base).items():
            rob[key] = {}
            for name in scn.CONTROLLERS:
                tr = simulate(name, gains[name], sc, True, f"{key} {name}")
                rob[key][name] = _row(scn.summarize(tr))
        from tdacm.experiments.compliant import TENDON_DAMPING, TENDON_STRAINS

        # the compliant arm as the law sees it on the ideal plant (every strain), and as a
        # tendon drive can move it: J_t on the bending strains, its pseudo-inverses damped
        # below 0.2 as in deploy/hil.yaml (docs/control.md 11)
        for key, strains, damping in (
                ("compliant_arm", None, None),
                ("compliant_arm_bending", TENDON_STRAINS, TENDON_DAMPING)):
            rob[key] = {}
            for name in scn.CONTROLLERS:
                tr = simulate(name, gains[name], base, True, f"{key} {name}", plant="full",
                              strains=strains, damping=damping)
                rob[key][name] = _row(scn.summarize(tr))
        payload["robustness"] = rob
        if n_random > 0:
            ric: dict[str, Any] = {}
            for name in scn.CONTROLLERS:
                vals = []
                for sc in scn.random_ic_scenarios(base, n_random):
                    s = _row(scn.summarize(simulate(name, gains[name], sc, True,
                                                    f"{sc.name} {name}")))
                    vals.append([s["vision"]["time"]["RMSE"], s["force"]["time"]["RMSE"],
                                 s["peak_contact_force_N"], float(s["diverged"])])
                a = np.array(vals)
                ric[name] = {
                    "n": n_random, "vision_rmse_time": [float(a[:, 0].mean()), float(a[:, 0].std())],
                    "force_rmse_time_N": [float(a[:, 1].mean()), float(a[:, 1].std())],
                    "peak_force_N": [float(a[:, 2].mean()), float(a[:, 2].std())],
                    "diverged": int(a[:, 3].sum()),
                }
            payload["random_initial_conditions"] = ric
            payload["initial_conditions"] = [_ic(sc) for sc in
                                             scn.random_ic_scenarios(base, n_random)]
    payload["files"] = _artifacts(out, traces, "compare", "all", figures, mcap)
    payload["table_samples"] = format_table(test3["printed"], "samples")
    payload["table_time"] = format_table(test3["printed"], "time")
    payload["table_projection_time"] = format_table(test3["projection"], "time")
    _write(out, payload)
    return payload


def _ic(sc: Scenario) -> dict[str, Any]:
    """The initial condition of a scenario as the compare payloads record it."""
    return {"name": sc.name, "p0_offset": [float(x) for x in sc.p0_offset],
            "rotvec0": [float(x) for x in sc.rotvec0], "seed": sc.seed}


def format_robustness(payload: dict[str, Any]) -> str:
    if "robustness" not in payload:
        return ""
    lines = ["Robustness (projection variant, 5 s Test 3; time-integral RMSE of ||e_s|| / e_f [N]"
             " / peak f_n [N])", f"{'scenario':20}" + "".join(f"{LABELS[n]:>28}"
                                                             for n in scn.CONTROLLERS)]
    for key, rows in payload["robustness"].items():
        cells = ""
        for n in scn.CONTROLLERS:
            r = rows[n]
            tag = "DIV " if r["diverged"] else ""
            cells += (f"{tag}{r['vision']['time']['RMSE']:>9.4f} /{r['force']['time']['RMSE']:>6.3f}"
                      f" /{r['peak_contact_force_N']:>6.2f}").rjust(28)
        lines.append(f"{key:20}{cells}")
    if "random_initial_conditions" in payload:
        for n, r in payload["random_initial_conditions"].items():
            v, f = r["vision_rmse_time"], r["force_rmse_time_N"]
            lines.append(f"random ICs (n={r['n']}) {LABELS[n]:9}: vision RMSE {v[0]:.4f} +- {v[1]:.4f}"
                         f", force RMSE {f[0]:.3f} +- {f[1]:.3f} N, diverged {r['diverged']}")
    return "\n".join(lines)
