"""Strain basis B(X) and the discretisation of the backbone into nodes (pure numpy).

xi(X) = xi* + B(X) q with xi* = [0 0 0 1 0 0] (straight, unstretched, along local x): the strain
of eq:main_strain, the paper's B q_a + xi_a^* (one constant section there). Sections
are piecewise polynomial in the local coordinate s = (X - X_s)/L_s: B has, per section, one
column per (active strain, power 0..degree). Nodes: X = 0, the Gauss-Legendre points of each
section, and each section's end (weight 0), so that every Magnus interval lies in one section.
Renda et al. (2018) sec. III; SoRoSim (Mathew et al. 2022) for the Zanna collocation points.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tdacm.model.params import STRAIN_NAMES, ArmParams

Array = NDArray[np.float64]
XI_STAR = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0])
ZANNA = (0.5 - math.sqrt(3.0) / 6.0, 0.5 + math.sqrt(3.0) / 6.0)


@dataclass(frozen=True)
class Discretisation:
    """The arrays the kernels need. N+1 nodes (node 0 = base, node N = tip).

    X (N+1,) m; w (N+1,) quadrature weights (m); H (N,) interval lengths; BZ (N, 2, 6, n_a) B at
    the two Zanna points of each interval; Bn (N, 6, n_a) B at nodes 1..N; labels (n_a,) names
    of the generalized coordinates, e.g. 'bend_z[s0,p1]'.
    """

    X: Array
    w: Array
    H: Array
    BZ: Array
    Bn: Array
    labels: tuple[str, ...]
    section_bounds: Array

    @property
    def n_a(self) -> int:
        return len(self.labels)


def _column_map(arm: ArmParams) -> list[tuple[int, int, int]]:
    """(section, strain index 0..5, power) for each column of B."""
    idx = [STRAIN_NAMES.index(s) for s in arm.basis.strains]
    cols = []
    for s, sec in enumerate(arm.basis.sections):
        for p in range(sec.degree + 1):
            for j in idx:
                cols.append((s, j, p))
    return cols


def basis_at(arm: ArmParams, X: float, section: int | None = None) -> Array:
    """B(X) (6, n_a); at a section boundary the left section is used unless given."""
    bounds = section_bounds(arm)
    if section is None:
        section = int(np.clip(np.searchsorted(bounds, X, side="left") - 1, 0, len(bounds) - 2))
    a, b = bounds[section], bounds[section + 1]
    s_loc = (X - a) / (b - a)
    cols = _column_map(arm)
    B = np.zeros((6, len(cols)))
    for c, (s, j, p) in enumerate(cols):
        if s == section:
            B[j, c] = s_loc**p
    return B


def section_bounds(arm: ArmParams) -> Array:
    fr = np.cumsum([0.0] + [s.length_fraction for s in arm.basis.sections])
    fr[-1] = 1.0
    return fr * arm.length


def discretise(arm: ArmParams) -> Discretisation:
    bounds = section_bounds(arm)
    gx, gw = np.polynomial.legendre.leggauss(arm.basis.gauss_points)
    X = [0.0]
    w = [0.0]
    sec_of = [0]
    for s in range(len(arm.basis.sections)):
        a, b = bounds[s], bounds[s + 1]
        for x, ww in zip(gx, gw, strict=True):
            X.append(a + (b - a) * (x + 1) / 2)
            w.append(ww * (b - a) / 2)
            sec_of.append(s)
        X.append(b)
        w.append(0.0)
        sec_of.append(s)
    Xa = np.array(X)
    N = len(X) - 1
    cols = _column_map(arm)
    na = len(cols)
    H = np.diff(Xa)
    BZ = np.zeros((N, 2, 6, na))
    Bn = np.zeros((N, 6, na))
    for k in range(1, N + 1):
        s = sec_of[k]
        for z in range(2):
            BZ[k - 1, z] = basis_at(arm, Xa[k - 1] + ZANNA[z] * H[k - 1], s)
        Bn[k - 1] = basis_at(arm, Xa[k], s)
    labels = tuple(f"{STRAIN_NAMES[j]}[s{s},p{p}]" for s, j, p in cols)
    return Discretisation(X=Xa, w=np.array(w), H=H, BZ=BZ, Bn=Bn, labels=labels,
                          section_bounds=bounds)


def stiffness_diag(arm: ArmParams) -> Array:
    """Sigma = diag(G J, E I, E I, E A, G A, G A) (N m^2, N); J = 2 I (circular)."""
    I, A, E, G = arm.I, arm.area, arm.young, arm.shear_modulus
    return np.array([G * 2 * I, E * I, E * I, E * A, G * A, G * A])


def damping_diag(arm: ArmParams) -> Array:
    """Kelvin-Voigt Upsilon = mu diag(J/(2(1+nu)), I, I, A, A/(2(1+nu)), A/(2(1+nu)))."""
    I, A, mu, s = arm.I, arm.area, arm.damping, 1.0 / (2.0 * (1.0 + arm.poisson))
    return mu * np.array([2 * I * s, I, I, A, A * s, A * s])


def inertia_diag(arm: ArmParams) -> Array:
    """M_a = rho diag(J, I, I, A, A, A) per unit length (kg m, kg/m)."""
    I, A = arm.I, arm.area
    return arm.density * np.array([2 * I, I, I, A, A, A])


def generalized_matrix(disc: Discretisation, diag: Array) -> Array:
    """int B^T diag B dX by the node quadrature (exact for the polynomial bases)."""
    na = disc.n_a
    out = np.zeros((na, na))
    for k in range(1, len(disc.X)):
        if disc.w[k] > 0:
            B = disc.Bn[k - 1]
            out += disc.w[k] * B.T @ (diag[:, None] * B)
    return out


def tendon_offsets(arm: ArmParams) -> Array:
    """(n_t, 3) tendon positions d_i = r (0, cos a_i, sin a_i) in the cross-section frame (m)."""
    a = np.asarray(arm.tendon_angles)
    return arm.tendon_radius * np.stack([np.zeros_like(a), np.cos(a), np.sin(a)], axis=1)


def strain_gram(d: Discretisation) -> Array:
    """(n_a, n_a) Gram matrix of the basis over the backbone, ``M = (1/L) int B^T B dX``, by
    the discretisation's quadrature: ``q_dot^T M q_dot`` is the mean square of the strain-rate
    field along the arm, whatever the basis (on one constant section M = I, so it is
    ``||q_dot||^2``; on a polynomial one the higher powers weigh 1/3, 1/5, ...)."""
    L = float(d.X[-1])
    M = np.einsum("i,ijk,ijl->kl", d.w[1:], d.Bn, d.Bn) / L
    return 0.5 * (M + M.T)

