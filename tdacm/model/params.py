"""Parameters of the coupled UAV + tendon-driven continuum arm + wall model (frozen pydantic).

Every field has a unit and a frame in its description; ``tdacm/model/presets/*.yaml`` hold the
paper's simulation rod (``seed``) and the experimental Nitinol rod (``experiment``). Loading from a
file is the caller's job (``SimParams.from_yaml`` reads a path; it is the only I/O in the model and
is a thin convenience for services and the CLI).
Paper s4 (its parameters); Renda et al. (2018) for the strain basis.
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path
from typing import Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from tdacm.errors import ConfigError

STRAIN_NAMES = ("torsion", "bend_y", "bend_z", "extension", "shear_y", "shear_z")
"""Order of xi = [kappa_x, kappa_y, kappa_z, nu_x, nu_y, nu_z]; the backbone runs along local x."""


FULL_DYNAMICS_BASIS = "quadratic"
"""The strain basis of the full dynamics in the sim (and of the controller's model of them):
one section, strains quadratic along the arm, 12 coordinates. Its tip error against a Cosserat
BVP is 0.004 / 0.015 / 0.049 % of the deflection at 0.1 / 0.5 / 2.5 N, against 25 / 21 / 18 %
for the paper's one constant section (benchmarks/model_accuracy.py), and its chain limit on
``seed_probe`` is 1.090 N, 0.5 % from the 8-section value (docs/envelope.md)."""


def plant_basis(dynamics: str, basis: str | None = None) -> str | None:
    """The basis a plant of ``dynamics`` ('full' or 'kinematic') runs on: ``basis`` if given,
    else :data:`FULL_DYNAMICS_BASIS` for the full dynamics and None (the preset's own, the
    paper's constant section) for the kinematic plant."""
    if basis is not None:
        return basis
    return FULL_DYNAMICS_BASIS if dynamics == "full" else None


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class Pose(_Frozen):
    """A rigid transform: translation (m) and unit quaternion (x, y, z, w) of child in parent."""

    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat_xyzw: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)

    @field_validator("quat_xyzw")
    @classmethod
    def _unit(cls, q: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
        n = math.sqrt(sum(c * c for c in q))
        if not 0.999 < n < 1.001:
            raise ValueError(f"expected a unit quaternion (x, y, z, w), got norm {n:.6f}")
        return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)

    def matrix(self) -> np.ndarray:
        """(4, 4) homogeneous transform."""
        from tdacm.quat import quat_to_R

        g = np.eye(4)
        g[:3, :3] = quat_to_R(np.asarray(self.quat_xyzw, dtype=float))
        g[:3, 3] = self.xyz
        return g


class Section(_Frozen):
    """One arm section of the strain basis: its length share and polynomial degree."""

    length_fraction: float = Field(1.0, gt=0.0, le=1.0, description="share of the arm length")
    degree: int = Field(0, ge=0, le=3, description="0 constant, 1 linear, 2 quadratic strain")


class BasisParams(_Frozen):
    """Strain basis B(X): piecewise polynomial over sections, on the selected strains."""

    strains: tuple[str, ...] = Field(
        ("torsion", "bend_y", "bend_z", "extension"),
        description=f"active strains, a subset of {STRAIN_NAMES}",
    )
    sections: tuple[Section, ...] = (Section(),)
    gauss_points: int = Field(3, ge=1, le=12, description="Gauss-Legendre points per section")

    @field_validator("strains")
    @classmethod
    def _known(cls, s: tuple[str, ...]) -> tuple[str, ...]:
        bad = [x for x in s if x not in STRAIN_NAMES]
        if bad or not s or len(set(s)) != len(s):
            raise ValueError(f"expected distinct strains from {STRAIN_NAMES}, got {s}")
        return tuple(x for x in STRAIN_NAMES if x in s)

    @model_validator(mode="after")
    def _fractions(self) -> BasisParams:
        tot = sum(sec.length_fraction for sec in self.sections)
        if abs(tot - 1.0) > 1e-9:
            raise ValueError(f"section length fractions must sum to 1, got {tot}")
        return self

    @classmethod
    def named(cls, name: str, strains: tuple[str, ...] | None = None) -> BasisParams:
        """Named bases: 'constant' (1 section, the paper's), 'sections<N>' (N constant sections),
        'linear', 'quadratic' (1 polynomial section), 'quadratic<N>' / 'linear<N>' (N sections)."""
        kw = {} if strains is None else {"strains": strains}
        import re

        m = re.fullmatch(r"(constant|sections|linear|quadratic|cubic)(\d*)", name)
        if m is None:
            raise ConfigError(f"expected a basis name like constant, sections3, linear, quadratic2; "
                              f"got {name!r}")
        kind, n = m.group(1), int(m.group(2) or 1)
        deg = {"constant": 0, "sections": 0, "linear": 1, "quadratic": 2, "cubic": 3}[kind]
        secs = tuple(Section(length_fraction=1.0 / n, degree=deg) for _ in range(n))
        gp = max(3, deg + 2)
        return cls(sections=secs, gauss_points=gp, **kw)


class ArmParams(_Frozen):
    """Tendon-driven continuum arm: circular backbone, tendons parallel to it (paper s4)."""

    length: float = Field(0.4, gt=0.0, description="backbone length l_c (m)")
    radius: float = Field(1e-3, gt=0.0, description="backbone radius (m)")
    density: float = Field(6450.0, gt=0.0, description="backbone density (kg/m^3)")
    young: float = Field(50e9, gt=0.0, description="Young's modulus E (Pa)")
    poisson: float = Field(0.33, gt=-1.0, lt=0.5, description="Poisson ratio; G = E/(2(1+nu))")
    damping: float = Field(1e9, ge=0.0, description="Kelvin-Voigt viscosity mu (Pa s); shear "
                           "terms use mu/(2(1+nu))")
    tendon_radius: float = Field(0.02, gt=0.0, description="tendon offset from the centreline (m)")
    tendon_angles: tuple[float, ...] = Field(
        (0.0, math.pi / 2, math.pi, 3 * math.pi / 2),
        description="tendon i sits at d_i = r (0, cos a_i, sin a_i) in the cross-section (rad "
        "from local +y toward +z): the defaults put T1 at +y, T2 at +z, T3 at -y, T4 at -z")
    tendon_stiffness: float = Field(2000.0, gt=0.0, description="axial stiffness of a tendon "
                                    "between spool and tip (N/m), used in displacement mode")
    tip_mass: float = Field(0.0, ge=0.0, description="rigid payload at the tip frame (kg)")
    tip_inertia: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0), description="payload principal inertia about the tip frame (kg m^2)")
    basis: BasisParams = BasisParams()

    @property
    def area(self) -> float:
        return math.pi * self.radius**2

    @property
    def I(self) -> float:  # noqa: E743 - the textbook symbol
        """Second moment of area (m^4)."""
        return math.pi * self.radius**4 / 4.0

    @property
    def shear_modulus(self) -> float:
        return self.young / (2.0 * (1.0 + self.poisson))

    @property
    def EI(self) -> float:
        return self.young * self.I

    @property
    def mass(self) -> float:
        return self.density * self.area * self.length + self.tip_mass


class InnerLoopParams(_Frozen):
    """Multirotor velocity/yaw-rate inner loop (PX4-like cascade) and actuator limits."""

    vel_bandwidth: float = Field(3.0, gt=0.0, description="velocity loop bandwidth (rad/s)")
    vel_integral: float = Field(1.0, ge=0.0, description="velocity integral gain (1/s^2)")
    att_bandwidth: float = Field(15.0, gt=0.0, description="attitude loop bandwidth (rad/s)")
    att_damping: float = Field(0.9, gt=0.0, description="attitude loop damping ratio")
    yaw_bandwidth: float = Field(8.0, gt=0.0, description="yaw-rate loop bandwidth (rad/s)")
    max_tilt: float = Field(math.radians(35.0), gt=0.0, lt=math.pi / 2, description="rad")
    thrust_min: float = Field(2.0, ge=0.0, description="total thrust lower limit (N)")
    thrust_max: float = Field(50.0, gt=0.0, description="total thrust upper limit (N)")
    torque_max: tuple[float, float, float] = Field((2.0, 2.0, 0.5), description="N m per axis")
    motor_time_constant: float = Field(0.02, gt=0.0, description="thrust/torque lag (s)")
    max_speed: float = Field(2.0, gt=0.0, description="velocity setpoint clamp (m/s)")
    max_yaw_rate: float = Field(1.5, gt=0.0, description="yaw-rate setpoint clamp (rad/s)")
    mass_estimate: float | None = Field(None, description="mass the loop feeds forward (kg); "
                                        "default: UAV + arm")


class UavParams(_Frozen):
    """The multirotor body: rigid, CoM at the `uav` frame (FLU), diagonal inertia."""

    mass: float = Field(2.3562, gt=0.0, description="kg (paper s4)")
    inertia: tuple[float, float, float] = Field((0.0217, 0.0217, 0.04), description="kg m^2")
    inner_loop: InnerLoopParams = InnerLoopParams()


class WallParams(_Frozen):
    """Static planar wall: penalty contact f_n = k_e p + c_e p_dot (>= 0), Coulomb friction."""

    enabled: bool = True
    point: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="a point on it (world)")
    normal: tuple[float, float, float] = Field(
        (0.0, -1.0, 0.0), description="unit normal pointing to the free side (world)")
    k_e: float = Field(1e4, ge=0.0, description="normal stiffness (N/m)")
    c_e: float = Field(0.0, ge=0.0, description="normal damping (N s/m)")
    mu: float = Field(0.0, ge=0.0, description="Coulomb friction coefficient")
    v_slip: float = Field(1e-3, gt=0.0, description="friction regularisation speed (m/s)")
    contact_offset: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0), description="contact point in the tip frame (m)")
    backbone_contact: bool = Field(
        True, description="also keep the backbone nodes out of the wall (same penalty); the "
        "F/T sensor reads the tip contact only")

    @field_validator("normal")
    @classmethod
    def _unit(cls, n: tuple[float, float, float]) -> tuple[float, float, float]:
        s = math.sqrt(sum(c * c for c in n))
        if s < 1e-9:
            raise ValueError("wall normal must be non-zero")
        return (n[0] / s, n[1] / s, n[2] / s)


class SensorParams(_Frozen):
    """F/T and mocap sensor models. Noise is drawn from a caller-supplied seeded rng."""

    ft_force_noise: float = Field(0.005, ge=0.0, description="F/T force noise std (N)")
    ft_torque_noise: float = Field(2.5e-5, ge=0.0, description="F/T torque noise std (N m)")
    ft_bias: tuple[float, float, float, float, float, float] = Field(
        (0.0,) * 6, description="constant F/T bias [m; f] (N m, N) in ft")
    mocap_pos_noise: float = Field(2e-4, ge=0.0, description="mocap position noise std (m)")
    mocap_rot_noise: float = Field(1e-3, ge=0.0, description="mocap rotation noise std (rad)")


class SimParams(_Frozen):
    """Everything the coupled model needs. Frames: world z up; uav FLU; arm along arm_base x."""

    arm: ArmParams = ArmParams()
    uav: UavParams = UavParams()
    wall: WallParams = WallParams()
    sensors: SensorParams = SensorParams()
    T_uav_base: Pose = Field(Pose(xyz=(0.15, 0.0, -0.05)), description="arm base in uav")
    T_tip_cam: Pose = Field(
        Pose(xyz=(-0.02, 0.0, 0.03), quat_xyzw=(-0.5, 0.5, -0.5, 0.5)),
        description="camera (optical: z along the tip x) in tip")
    T_tip_ft: Pose = Field(
        Pose(xyz=(0.0, 0.0, 0.0), quat_xyzw=(0.5, 0.5, 0.5, 0.5)),
        description="F/T frame (z along the tip x, ATI tool axis) in tip")
    gravity: tuple[float, float, float] = Field((0.0, 0.0, -9.81), description="m/s^2 world")
    dt: float = Field(1e-3, gt=0.0, description="integration step (s)")
    theta: float = Field(0.55, ge=0.5, le=1.0, description="implicitness of the step")

    @classmethod
    def preset(cls, name: str) -> SimParams:
        """'seed' (paper's simulation rod), 'seed_probe' (the same with the Tests' probe) or
        'experiment' (paper's Nitinol rod)."""
        try:
            text = resources.files("tdacm.model.presets").joinpath(f"{name}.yaml").read_text()
        except FileNotFoundError:
            raise ConfigError(
                f"expected preset 'seed', 'seed_probe' or 'experiment', got {name!r}") from None
        return cls.from_dict(yaml.safe_load(text))

    @classmethod
    def from_dict(cls, d: dict) -> SimParams:
        try:
            return cls.model_validate(d)
        except ValidationError as e:
            raise ConfigError(str(e)) from e

    @classmethod
    def from_yaml(cls, path: str | Path) -> SimParams:
        return cls.from_dict(yaml.safe_load(Path(path).read_text()))

    def with_basis(self, basis: BasisParams | str) -> SimParams:
        b = BasisParams.named(basis, self.arm.basis.strains) if isinstance(basis, str) else basis
        return self.model_copy(update={"arm": self.arm.model_copy(update={"basis": b})})

    def updated(self, **kw: object) -> SimParams:
        """Copy with nested overrides, e.g. updated(arm={'damping': 0}) (validated)."""
        d = self.model_dump()
        for k, v in kw.items():
            if isinstance(v, dict) and isinstance(d.get(k), dict):
                d[k] = {**d[k], **v}
            else:
                d[k] = v
        return SimParams.from_dict(d)


ArmMode = Literal["tension", "displacement"]
