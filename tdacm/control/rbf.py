"""Gaussian radial-basis networks for the uncertainty estimates (eq:uncertain_parts).

Delta_hat = W_hat^T phi(z), with phi_j(z) = exp(-||z - c_j||^2 / (2 b_j^2)). Centres and widths
come from configuration; the weights are adapted online (see :mod:`tdacm.control.adaptive`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from tdacm.control._kernels import rbf_exponents
from tdacm.errors import ConfigError, ShapeError

Array = NDArray[np.float64]


@dataclass(frozen=True)
class RBFBasis:
    """Gaussian bases phi (eq:uncertain_parts): ``centres`` (n_phi, n_z), ``widths`` (n_phi,).

    ``z`` is in the units of the input it is built from (see :func:`rbf_inputs`).
    """

    centres: tuple[tuple[float, ...], ...]
    widths: tuple[float, ...]
    _c: Array = field(init=False, repr=False, compare=False)
    _b2: Array = field(init=False, repr=False, compare=False)
    _neg_b2: Array = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        c = np.asarray(self.centres, dtype=float)
        b = np.asarray(self.widths, dtype=float)
        if c.ndim != 2 or c.shape[0] == 0:
            raise ShapeError(f"expected centres of shape (n_phi, n_z), got {c.shape}")
        if b.shape != (c.shape[0],):
            raise ShapeError(f"expected {c.shape[0]} widths, got shape {b.shape}")
        if np.any(b <= 0.0):
            raise ConfigError(f"RBF widths must be > 0, got {self.widths}")
        object.__setattr__(self, "_c", c)
        object.__setattr__(self, "_b2", 2.0 * b * b)
        object.__setattr__(self, "_neg_b2", -(2.0 * b * b))  # -d2 / b2 == d2 / -b2 exactly

    @property
    def n_phi(self) -> int:
        return int(self._c.shape[0])

    @property
    def n_z(self) -> int:
        return int(self._c.shape[1])

    def __call__(self, z: Array) -> Array:
        """phi(z): (n_phi,) in [0, 1] for z (n_z,)."""
        z = np.asarray(z, dtype=float)
        if z.shape != (self.n_z,):
            raise ShapeError(f"expected an RBF input of shape ({self.n_z},), got {z.shape}")
        return self.phi(z)

    def phi(self, z: Array) -> Array:
        """phi(z) for a float64 z (n_z,) as :func:`rbf_inputs` makes it, unchecked (the
        controller's per-wrench path); the same arithmetic as calling the basis."""
        d2 = np.add.reduce((self._c - z) ** 2, axis=1)  # np.sum's own reduction
        return np.exp(d2 / self._neg_b2)

    def phi3(self, z0: float, z1: float, z2: float) -> Array:
        """:meth:`phi` of z = (z0, z1, z2) for a basis over 3 inputs (the controller's
        [||e_s||, e_f, f_dn]), bit for bit: the squared distances compiled
        (:func:`tdacm.control._kernels.rbf_exponents`), numpy's exp."""
        if self._c.shape[1] != 3:
            raise ShapeError(f"phi3 needs a basis over 3 inputs, this one has {self.n_z}")
        return np.exp(rbf_exponents(self._c, self._neg_b2, z0, z1, z2))

    @staticmethod
    def grid(lo: tuple[float, ...], hi: tuple[float, ...], n: int, width: float) -> RBFBasis:
        """A regular grid of n points per input dimension between lo and hi, one common width."""
        if len(lo) != len(hi) or n < 1:
            raise ConfigError(f"grid needs lo/hi of equal length and n >= 1, got {lo}, {hi}, {n}")
        axes = [np.linspace(a, b, n) for a, b in zip(lo, hi, strict=True)]
        mesh = np.meshgrid(*axes, indexing="ij")
        pts = np.stack([m.ravel() for m in mesh], axis=1)
        return RBFBasis(
            centres=tuple(tuple(float(v) for v in row) for row in pts),
            widths=tuple(width for _ in range(pts.shape[0])),
        )


def rbf_inputs(e_s_norm: float, e_f: float, f_dn: float) -> Array:
    """The network input z = [||e_s||, e_f (N), f_dn (N)] (3,), shared by phi_s and phi_f."""
    return np.array([e_s_norm, e_f, f_dn], dtype=float)
