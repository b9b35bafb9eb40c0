"""The basis the sim and the controller's model run on, per dynamics (issue 16, item 3)."""

from __future__ import annotations

from tdacm.model.system import CoupledSystem


def test_the_full_dynamics_run_on_the_converged_quadratic_basis():
    """plant_basis: the full dynamics default to FULL_DYNAMICS_BASIS, the kinematic plant to
    the preset's own constant section; a named basis always wins. The sim and the controller
    both use it, so arm/state has the coordinates the controller's model expects."""
    from services.controller.service import ControllerSettings, build_core
    from services.sim.service import SimSettings
    from tdacm.model.params import FULL_DYNAMICS_BASIS, plant_basis

    assert plant_basis("full") == FULL_DYNAMICS_BASIS == "quadratic"
    assert plant_basis("kinematic") is None and plant_basis("full", "sections3") == "sections3"
    full = SimSettings(preset="seed_probe", dynamics="full").sim_params()
    kin = SimSettings(preset="seed_probe", dynamics="kinematic").sim_params()
    assert CoupledSystem(full).n_q == 12 and CoupledSystem(kin).n_q == 4
    core = build_core(ControllerSettings(jacobian="model", model_preset="seed_probe",
                                         plant_dynamics="full"))
    assert core.params.system.n_q == 12
    assert build_core(ControllerSettings(jacobian="model", model_preset="seed_probe")
                      ).params.system.n_q == 4
