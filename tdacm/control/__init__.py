"""Hybrid vision/force control of the TD-ACM (paper eq:final_control_law, eq:adaptation_laws):
the proposed CFTSMC with RBF-network estimates, the PD/PI and CISMC baselines, and their building blocks.

- :mod:`.shaping`: sig, Theta (eq:theta_FNFTSM), sat (eq:sat_s, eq:sat_f).
- :mod:`.rbf`: Gaussian bases phi_s, phi_f (eq:uncertain_parts).
- :mod:`.adaptive`: adaptive laws (eq:adaptation_laws) with the sign derived from eq:V_def.
- :mod:`.linalg`: damped pseudo-inverse with a report, lambda_1 (assum:decoupler), the force
  projector of the projection variant.
- :mod:`.laws`: :class:`CFTSMC`, :class:`PDPI`, :class:`CISMC`, all ``step(state, inputs) ->
  (state, output)``, pure and deterministic (errors e_s = s_d - s, e_f = f_dn - f_n).

- :mod:`.delay`: :class:`DelayCompensated`, any law with its force channel compensated for a
  loop delay (a Smith predictor on k_e_hat; off unless asked for).
- :mod:`.core`: :class:`ControllerCore`, the pure stamp-driven core of the controller service.
- :mod:`.fastpath`: the per-wrench fast path's one-entry identity memos (pseudo-inverses and
  the like are reused while the core hands the same arrays; bit-identical) and ``evolve``.

Re-simulation (``tdacm resim FILE --service controller``)::

    from services.controller.service import ControllerSettings, build_core
    from tdacm.control.core import LinesEvent, WrenchEvent, VehicleEvent, ArmEvent, \
        ReferenceEvent, SafetyEvent, OperatorEvent
    core = build_core(ControllerSettings(**logged_settings))   # same settings as the run
    for ev in events_sorted_by_stamp:    # decoded from vision/lines, force/wrench, vehicle/state,
        outputs = core.step(ev)          # arm/state, controller/reference, safety/state,
                                         # operator/cmd (header.stamp_ns -> stamp_ns)
    # outputs: VehicleCmd (vehicle/cmd), ArmCmd (arm/cmd), Status (controller/status)

The core reads no clock: the same events in the same order give bit-identical outputs. Ties
in stamp are processed in log order. ``core_step(params, state, event)`` is the functional form.

See docs/control.md for the signs, the printed law versus the projection variant, and the
metric conventions.
"""

from tdacm.control.adaptive import AdaptiveParams
from tdacm.control.core import ControllerCore, CoreParams, core_step
from tdacm.control.delay import DelayCompensated
from tdacm.control.laws import (
    CFTSMC,
    CISMC,
    PDPI,
    CFTSMCGains,
    CISMCGains,
    ControlInputs,
    ControllerState,
    ControlOutput,
    HybridController,
    HybridParams,
    PDPIGains,
)
from tdacm.control.linalg import DampingParams, PinvReport, damped_pinv, force_projector, lambda_1
from tdacm.control.rbf import RBFBasis
from tdacm.control.shaping import Theta, ThetaParams, sat, sig

__all__ = [
    "CFTSMC",
    "CISMC",
    "PDPI",
    "AdaptiveParams",
    "CFTSMCGains",
    "CISMCGains",
    "ControlInputs",
    "ControlOutput",
    "ControllerCore",
    "ControllerState",
    "CoreParams",
    "DampingParams",
    "DelayCompensated",
    "HybridController",
    "HybridParams",
    "PDPIGains",
    "PinvReport",
    "RBFBasis",
    "Theta",
    "ThetaParams",
    "core_step",
    "damped_pinv",
    "force_projector",
    "lambda_1",
    "sat",
    "sig",
]
