"""The arm model's tendon map for the tendon service: pulls, their Jacobian, and the strains
estimated back from measured pulls.

Pulls are ``l0 - l(q)`` (m, > 0 when a tendon is wound in) on the model of a preset; the
estimate fits only the coordinates the tendons actuate (bending): what they cannot fit is
tendon stretch. Pure: a model in, arrays out (the service reads the motors).
"""

from __future__ import annotations

import numpy as np

from tdacm.control.linalg import dls


class TendonModel:
    """The arm model's tendon map: pulls ``l0 - l(q)`` (m) and their Jacobian ``-G(q)``."""

    def __init__(self, preset: str, tendon_radius: float | None,
                 strains: list[str] | tuple[str, ...] = ("bend_y", "bend_z")) -> None:
        # imported here, as in the service before: the model (and its numba kernels) loads
        # only when a tendon service is set up, not when the module is imported
        from tdacm.model.params import SimParams
        from tdacm.model.system import CoupledSystem

        params = SimParams.preset(preset)
        if tendon_radius is not None:
            params = params.model_copy(update={
                "arm": params.arm.model_copy(update={"tendon_radius": tendon_radius})})
        self.system = CoupledSystem(params)
        self.n_q = self.system.n_q
        self.l0 = self.system.tendon_rest_lengths
        self.coords = list(self.system.strain_coords(strains))

    def pulls(self, q: np.ndarray) -> np.ndarray:
        return np.asarray(self.l0 - self.system.tendon_lengths(q))

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """d pull / dq (n_t, n_q)."""
        return -np.asarray(self.system.tendon_jacobian(q))

    def estimate(self, q: np.ndarray, pull: np.ndarray, vel: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        """One Gauss-Newton step of q (n_q,) toward the measured pulls, and q_dot, over the
        actuated coordinates (least squares: what they cannot fit is tendon stretch).

        The step is damped (:func:`dls`; its fixed point is exact). The rates are one solve, not
        iterated, so they take the plain least-squares solution of the tall J (n_t tendons over
        fewer strains): with dls's damping they read sigma^2 / (sigma^2 + 1e-6) low, 0.8 % on
        the seed arm, whose sigma^2 is 1.28e-4 m^2."""
        c = self.coords
        q = np.array(q, dtype=float)
        q[c] += dls(self.jacobian(q)[:, c], pull - self.pulls(q))
        q_dot = np.zeros(self.n_q)
        q_dot[c] = np.linalg.lstsq(self.jacobian(q)[:, c], vel, rcond=None)[0]
        return q, q_dot
