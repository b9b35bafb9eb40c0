"""The controller's gains settings (issue 19 item 4): ``gains_preset``, ``gains_file`` and the
typed ``gains.<law>.<gain>`` section, through the service's own settings loader and, for a bad
file, the real process (exit 2 with the reason)."""

from __future__ import annotations

from pathlib import Path

import pytest

from services.controller.service import (
    ControllerSettings,
    build_core,
    controller_gains,
    controller_k_e_hat,
)
from services.experiments.gains_io import gains_files, read_gains_file
from services.runtime.settings import load_settings
from tdacm.control.gains import (
    PDPIGainModel,
    ProposedGains,
    dump_gains_yaml,
    full_gains,
    packaged_gains_path,
    parse_gains_yaml,
)
from tdacm.control.laws import HybridParams
from tdacm.errors import ConfigError


def _st(*sets: str) -> ControllerSettings:
    return load_settings(ControllerSettings, None, ["jacobian=camera", *sets])


def _law_gains(st: ControllerSettings) -> object:
    return build_core(st).params.controller.gains  # type: ignore[attr-defined]


def test_the_presets_and_the_overrides() -> None:
    tuned = parse_gains_yaml(packaged_gains_path("proposed", "ideal").read_text()).model()
    assert controller_gains(_st())[0] == tuned  # the default: the shipped tuned file
    assert _law_gains(_st()) == tuned.build()
    assert controller_gains(_st("gains_preset=hand"))[0] == ProposedGains()
    hand_full = parse_gains_yaml(packaged_gains_path("proposed", "full").read_text())
    for plant in ("kinematic", "full"):  # 'full': the full dynamics' file on either plant
        got, source = controller_gains(_st("gains_preset=full", f"plant_dynamics={plant}"))
        assert got == hand_full.model() == full_gains("proposed").model()
        assert source.endswith("proposed_full.yaml (hand-set, docs/full_dynamics.md, 2026-12-22)")
    # on the full plant the default, 'tuned', is the shipped full file too (hand-set as shipped)
    assert controller_gains(_st("plant_dynamics=full"))[0] == hand_full.model()
    assert controller_gains(_st("plant_dynamics=full", "gains_preset=tuned"))[0] == \
        hand_full.model()
    got, source = controller_gains(_st("gains.proposed.C1_s=0.7", "gains.pd_pi.K_p=9"))
    assert got == tuned.model_copy(update={"C1_s": 0.7}) and "proposed_ideal.yaml" in source
    assert _law_gains(_st("law=pd_pi", "gains_preset=hand", "gains.pd_pi.K_p=9")) == \
        PDPIGainModel(K_p=9.0).build()
    with pytest.raises(ConfigError, match=r"unknown key 'gains\.proposed\.C9'"):
        _st("gains.proposed.C9=1")
    with pytest.raises(ConfigError, match="C1_s"):
        build_core(_st("gains.proposed.C1_s=-1"))


def test_settings_written_before_the_typed_gains_still_load() -> None:
    """A log's settings record from before (``tuned``, a flat ``gains`` mapping) means what it
    meant: the hand defaults, and the flat gains over them for the law."""
    old = ControllerSettings.model_validate({"law": "pd_pi", "tuned": False,
                                             "gains": {"K_p": 3.0}, "jacobian": "camera"})
    assert old.gains_preset == "hand" and old.gains.pd_pi.K_p == 3.0  # type: ignore[attr-defined]
    assert controller_gains(old)[0] == PDPIGainModel(K_p=3.0)
    kept = ControllerSettings.model_validate({"tuned": True, "gains": {}})
    assert kept.gains_preset is None and controller_gains(kept)[0] == controller_gains(_st())[0]
    with pytest.raises(ValueError, match="C9"):
        ControllerSettings.model_validate({"gains": {"C9": 1.0}})


def _tuning_payload() -> dict:  # the fields gains_files reads of a tuning run's payload
    return {"plant": "ideal", "budget": 3, "max_budget": None, "seed": 2, "batch": 3,
            "n_startup": 2, "projection": False, "sampler": "tpe", "optuna": "4",
            "scenario": {"name": "tune", "duration_s": 0.5, "p0_offset": (0.0, 0.1, 0.0)}}


def test_a_tuner_file_is_what_gains_file_loads(tmp_path: Path) -> None:
    res = {"pd_pi": {"best_gains": {"K_p": 2.5, "K_d": 0.01, "K_pf": 7.0, "K_if": 8.0},
                     "best_cost": 3.0, "default_cost": 4.0, "trials": 3}}
    f = gains_files(_tuning_payload(), res, date="2026-12-22")["pd_pi"]
    assert f.provenance.command.startswith("tdacm experiment tune --plant ideal --budget 3")
    assert f.provenance.trials == 3 and f.provenance.best_cost == 3.0
    p = tmp_path / "pd_pi_ideal.yaml"
    p.write_text(dump_gains_yaml(f))
    assert read_gains_file(p) == f
    st = _st("law=pd_pi", f"gains_file={p}", "gains.pd_pi.K_if=1.5")
    assert _law_gains(st) == PDPIGainModel(K_p=2.5, K_d=0.01, K_pf=7.0, K_if=1.5).build()
    with pytest.raises(ConfigError, match="holds the gains of pd_pi, not of cismc"):
        build_core(_st("law=cismc", f"gains_file={p}"))
    with pytest.raises(ConfigError, match="No such file"):
        build_core(_st(f"gains_file={tmp_path / 'none.yaml'}"))
    # a missing file says where gains files come from
    with pytest.raises(ConfigError, match=r"none\.yaml.*tdacm experiment tune --install"):
        controller_gains(_st(f"gains_file={tmp_path / 'none.yaml'}"))


def test_k_e_hat_is_the_plants_and_a_full_files(tmp_path: Path) -> None:
    """k_e_hat: the paper's on the kinematic plant (whatever the gains), the gains file's on the
    full plant, the shipped full file's where the gains come from elsewhere, a setting first."""
    shipped = {law: full_gains(law).k_e_hat for law in ("pd_pi", "cismc", "proposed")}
    assert len(set(shipped.values())) == 3  # one per law: the law's own force-gain units
    for law, k in shipped.items():
        assert controller_k_e_hat(_st(f"law={law}")) == HybridParams.k_e_hat
        assert controller_k_e_hat(_st(f"law={law}", "gains_preset=full")) == HybridParams.k_e_hat
        assert controller_k_e_hat(_st(f"law={law}", "plant_dynamics=full")) == k
        assert controller_k_e_hat(_st(f"law={law}", "plant_dynamics=full",
                                      "gains_preset=hand")) == k
        ideal = packaged_gains_path(law, "ideal")
        assert controller_k_e_hat(_st(f"law={law}", "plant_dynamics=full",
                                      f"gains_file={ideal}")) == k
        assert controller_k_e_hat(_st(f"law={law}", "plant_dynamics=full", "k_e_hat=3")) == 3.0
    own = full_gains("pd_pi").model_copy(update={"k_e_hat": 25.0})
    p = tmp_path / "pd_pi_full.yaml"
    p.write_text(dump_gains_yaml(own))
    assert controller_k_e_hat(_st("law=pd_pi", "plant_dynamics=full", f"gains_file={p}")) == 25.0
    assert controller_k_e_hat(_st("law=pd_pi", f"gains_file={p}")) == HybridParams.k_e_hat


def test_a_bad_gains_file_stops_the_service_with_exit_2(run_service, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    good = packaged_gains_path("proposed", "ideal").read_text()
    bad = tmp_path / "proposed_ideal.yaml"
    bad.write_text(good.replace("  C1_s:", "  C9_s: 1.0\n  C1_s:"))
    p = run_service("controller", "jacobian=camera", f"gains_file={bad}")
    assert p.wait(60) == 2, p.output()
    assert "unknown gains ['C9_s']" in p.output() and str(bad) in p.output()
    bad.write_text(good.replace("  k_s:", "  k_x:"))
    p = run_service("controller", "jacobian=camera", f"gains_file={bad}")
    assert p.wait(60) == 2, p.output()
    assert "missing gains ['k_s']" in p.output()
