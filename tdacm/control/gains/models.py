"""The gains of each control law as one typed model, and the tuned-gains file (issue 19 item 4).

One pydantic model per law (:class:`ProposedGains`, :class:`PDPIGainModel`,
:class:`CISMCGainModel`), flat and named as the tuner and ``--set gains.<law>.<gain>`` name
them. Every default is the law's own dataclass default (:class:`tdacm.control.laws.CFTSMCGains`,
:class:`~tdacm.control.laws.PDPIGains`, :class:`~tdacm.control.laws.CISMCGains`): each gain's
default is written once, there. :meth:`LawGains.build` maps a model onto that dataclass, whose
checks (``__post_init__``) also validate the model.

Tuned gains are data: a YAML file per law and plant (:class:`GainsFile`: ``law``, ``plant``,
``gains``, ``provenance``), shipped beside this module as ``<law>_<plant>.yaml``, written by
``tdacm experiment tune --install`` and read by the controller service (``gains_preset`` /
``gains_file``). Pure: :func:`parse_gains_yaml` and :func:`dump_gains_yaml` turn text into
models and back; the services read and write the files.
"""

from __future__ import annotations

from abc import ABC
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal

import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    ValidationError,
    create_model,
    model_validator,
)

from tdacm.control.adaptive import AdaptiveParams
from tdacm.control.laws import CFTSMCGains, CISMCGains, HybridParams, PDPIGains
from tdacm.control.shaping import ThetaParams
from tdacm.errors import ConfigError

_P, _B, _C = CFTSMCGains(), PDPIGains(), CISMCGains()  # the single source of the defaults

LawName = Literal["proposed", "pd_pi", "cismc"]
TuningPlant = Literal["ideal", "full"]


class LawGains(BaseModel, ABC):
    """The flat gains of one law; ``tuned``: those the tuner searches (every one of them is in
    a tuned file), the others keep their defaults there; ``gains_type``: the law's gains
    dataclass, whose fields a flat model names one for one."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    law: ClassVar[str]
    tuned: ClassVar[tuple[str, ...]]
    gains_type: ClassVar[type]

    def build(self, adaptation_sign: str = "lyapunov") -> Any:
        """The law's gains dataclass (ConfigError where it rejects them); a flat model's
        fields are the dataclass's, so they map one for one (``adaptation_sign``: the proposed
        law's only)."""
        return self.gains_type(**self.model_dump())

    @model_validator(mode="after")
    def _valid(self) -> LawGains:
        self.build()  # the dataclass's checks, once, where the gains come in
        return self

    def tuned_gains(self) -> dict[str, float]:
        """The tuned gains only (what a tuned file carries)."""
        return {k: float(getattr(self, k)) for k in self.tuned}


class ProposedGains(LawGains):
    """CFTSMC + RBFNN (eq:final_control_law, eq:adaptation_laws, eq:theta_FNFTSM): the shaper
    constants of e_s (``*_s``) and e_f (``*_f``), k_s (1/s, feature units), delta_s (feature
    units), k_f (m/s), delta_f (N), the adaptation gains Gamma_s, Gamma_f and lambda_s."""

    law: ClassVar[str] = "proposed"
    gains_type: ClassVar[type] = CFTSMCGains
    tuned: ClassVar[tuple[str, ...]] = ("C1_s", "C2_s", "k_s", "C1_f", "C2_f", "k_f",
                                        "Gamma_s", "Gamma_f")
    C1_s: float = Field(_P.theta_s.C1, description="Theta(e_s): C1")
    C2_s: float = Field(_P.theta_s.C2, description="Theta(e_s): C2")
    M_s: float = Field(_P.theta_s.M, description="Theta(e_s): M > 1")
    N_s: float = Field(_P.theta_s.N, description="Theta(e_s): N in (0, 1)")
    J_s: float = Field(_P.theta_s.J, description="Theta(e_s): J")
    Qexp_s: float = Field(_P.theta_s.Qexp, description="Theta(e_s): the paper's Q")
    C1_f: float = Field(_P.theta_f.C1, description="Theta(e_f): C1")
    C2_f: float = Field(_P.theta_f.C2, description="Theta(e_f): C2")
    M_f: float = Field(_P.theta_f.M, description="Theta(e_f): M > 1")
    N_f: float = Field(_P.theta_f.N, description="Theta(e_f): N in (0, 1)")
    J_f: float = Field(_P.theta_f.J, description="Theta(e_f): J")
    Qexp_f: float = Field(_P.theta_f.Qexp, description="Theta(e_f): the paper's Q")
    k_s: float = Field(_P.k_s, description="1/s: the vision switching gain")
    delta_s: float = Field(_P.delta_s, description="feature units: its boundary layer")
    k_f: float = Field(_P.k_f, description="m/s: the force switching gain")
    delta_f: float = Field(_P.delta_f, description="N: its boundary layer")
    Gamma_s: float = Field(_P.adaptive.Gamma_s, description="adaptation gain of W_hat_s")
    Gamma_f: float = Field(_P.adaptive.Gamma_f, description="adaptation gain of W_hat_f")
    lambda_s: float = Field(_P.adaptive.lambda_s, description="lambda_s > 0")

    def build(self, adaptation_sign: str = "lyapunov") -> CFTSMCGains:
        return CFTSMCGains(
            theta_s=ThetaParams(C1=self.C1_s, C2=self.C2_s, M=self.M_s, N=self.N_s, J=self.J_s,
                                Qexp=self.Qexp_s),
            theta_f=ThetaParams(C1=self.C1_f, C2=self.C2_f, M=self.M_f, N=self.N_f, J=self.J_f,
                                Qexp=self.Qexp_f),
            k_s=self.k_s, delta_s=self.delta_s, k_f=self.k_f, delta_f=self.delta_f,
            adaptive=AdaptiveParams(Gamma_s=self.Gamma_s, Gamma_f=self.Gamma_f,
                                    lambda_s=self.lambda_s,
                                    sign=adaptation_sign),  # type: ignore[arg-type]
        )


class PDPIGainModel(LawGains):
    """PD on e_s, PI on e_f (:class:`tdacm.control.laws.PDPIGains`)."""

    law: ClassVar[str] = "pd_pi"
    gains_type: ClassVar[type] = PDPIGains
    tuned: ClassVar[tuple[str, ...]] = ("K_p", "K_d", "K_pf", "K_if")
    K_p: float = Field(_B.K_p, description="1/s on e_s")
    K_d: float = Field(_B.K_d, description="on de_s/dt")
    tau_d: float = Field(_B.tau_d, description="s: the derivative's filter")
    K_pf: float = Field(_B.K_pf, description="1/s on e_f")
    K_if: float = Field(_B.K_if, description="1/s^2 on int e_f")


class CISMCGainModel(LawGains):
    """Cascaded integral sliding mode (:class:`tdacm.control.laws.CISMCGains`)."""

    law: ClassVar[str] = "cismc"
    gains_type: ClassVar[type] = CISMCGains
    tuned: ClassVar[tuple[str, ...]] = ("k_i", "k_sigma", "eta", "k_if", "k_sigmaf", "eta_f")
    k_i: float = Field(_C.k_i, description="vision surface: integral gain")
    k_sigma: float = Field(_C.k_sigma, description="vision reaching law: linear gain")
    eta: float = Field(_C.eta, description="vision reaching law: switching gain")
    phi: float = Field(_C.phi, description="vision boundary layer")
    k_if: float = Field(_C.k_if, description="force surface: integral gain")
    k_sigmaf: float = Field(_C.k_sigmaf, description="force reaching law: linear gain")
    eta_f: float = Field(_C.eta_f, description="force reaching law: switching gain")
    phi_f: float = Field(_C.phi_f, description="N: force boundary layer")


GAIN_MODELS: dict[str, type[LawGains]] = {m.law: m for m in (PDPIGainModel, CISMCGainModel,
                                                              ProposedGains)}
"""Each law's gains model, in the order of the paper's table."""


def gains_model(law: str) -> type[LawGains]:
    """The gains model of ``law`` (ConfigError naming the laws otherwise)."""
    if law not in GAIN_MODELS:
        raise ConfigError(f"controller must be one of {list(GAIN_MODELS)}, got {law!r}")
    return GAIN_MODELS[law]


def _messages(exc: ValidationError) -> str:
    out = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"] if p not in _TAGS)  # not the union's tag
        msg = str(err["msg"]).removeprefix("Value error, ")
        out.append(f"unknown gain {loc!r}" if err["type"] == "extra_forbidden"
                   else f"{loc}: {msg}" if loc else msg)
    return "; ".join(out)


def law_gains(law: str, gains: LawGains | Mapping[str, float] | None = None) -> LawGains:
    """``law``'s gains: a model as it is, or a flat mapping over the defaults (None: the
    defaults). ConfigError on an unknown gain, a model of another law or a rejected value."""
    model = gains_model(law)
    if isinstance(gains, LawGains):
        if not isinstance(gains, model):
            raise ConfigError(f"{type(gains).__name__} are not the gains of {law}")
        return gains
    try:
        return model.model_validate(dict(gains or {}))
    except ValidationError as exc:
        raise ConfigError(f"gains of {law}: {_messages(exc)} (known: "
                          f"{list(model.model_fields)})") from None


def _overrides(model: type[LawGains]) -> type[BaseModel]:
    fields: Any = {k: (float | None, Field(None, description=f.description))
                   for k, f in model.model_fields.items()}
    return create_model(f"{model.__name__}Overrides", __config__=ConfigDict(extra="forbid"),
                        **fields)


ProposedOverrides = _overrides(ProposedGains)
PDPIOverrides = _overrides(PDPIGainModel)
CISMCOverrides = _overrides(CISMCGainModel)


class GainOverrides(BaseModel):
    """Settings section ``gains``: per law, the gains set over the preset or file (None: the
    preset's or the file's; ``--set gains.proposed.C1_s=0.7``)."""

    model_config = ConfigDict(extra="forbid")
    proposed: ProposedOverrides = Field(default_factory=ProposedOverrides)  # type: ignore[valid-type]
    pd_pi: PDPIOverrides = Field(default_factory=PDPIOverrides)  # type: ignore[valid-type]
    cismc: CISMCOverrides = Field(default_factory=CISMCOverrides)  # type: ignore[valid-type]

    def apply(self, base: LawGains) -> LawGains:
        """``base`` with the gains set here for its law (validated as a whole)."""
        section: BaseModel = getattr(self, base.law)
        update = {k: v for k, v in section.model_dump().items() if v is not None}
        return law_gains(base.law, {**base.model_dump(), **update})


class Provenance(BaseModel):
    """Where tuned gains come from: the command and commit that produced them, the date (UTC),
    the budget, seed and trials run, and the best and the hand-set gains' costs
    (tdacm.experiments.tune.cost) in the tuning scenario."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    origin: Literal["tuned"] = "tuned"
    command: str
    date: str = Field(pattern=r"^\d{4}-\d{2}-\d{2}")
    commit: str = ""
    procedure: str
    budget: int = Field(ge=1)
    seed: int
    trials: int = Field(ge=1)
    best_cost: float
    default_cost: float
    projection: bool = False
    scenario: dict[str, Any] = Field(default_factory=dict)
    notes: str = ""

    def describe(self) -> str:
        """One line for a log: the command and the date."""
        return f"{self.command}, {self.date}"


class HandSetProvenance(BaseModel):
    """Where hand-set gains come from: ``origin`` 'hand-set', the document that derives them
    (``source``, a path in the repository), the commit and the session (``author``) that set
    them, and the date (UTC). No tuner ran, so no budget or cost."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    origin: Literal["hand-set"]
    source: str = Field(min_length=1)
    commit: str = Field(pattern=r"^[0-9a-f]{7,40}$")
    author: str = ""
    date: str = Field(pattern=r"^\d{4}-\d{2}-\d{2}")
    notes: str = ""

    def describe(self) -> str:
        """One line for a log: hand-set, where, when."""
        return f"hand-set, {self.source}, {self.date}"


def _origin(v: Any) -> str:
    """The provenance's kind: its ``origin`` ('tuned' where a file written before
    hand-set files has none)."""
    return str(v.get("origin", "tuned") if isinstance(v, dict) else v.origin)


AnyProvenance = Annotated[Annotated[Provenance, Tag("tuned")]
                          | Annotated[HandSetProvenance, Tag("hand-set")], Discriminator(_origin)]
_TAGS = ("tuned", "hand-set")


class GainsFile(BaseModel):
    """A gains file: ``law`` on ``plant`` ('ideal': the velocity plant the controller's
    'kinematic' dynamics assume; 'full': the UAV + compliant arm), every tuned gain of the law
    in ``gains`` (the others keep their defaults), the ``provenance`` (tuned or hand-set) and
    ``k_e_hat`` (N/m, HybridParams.k_e_hat: the contact stiffness the force gains are scaled
    by, eq:final_control_law's k_e_hat^-1 u_f). The full plant's file must carry it (there the
    force reaches the wall through the UAV's admittance, 10-600 N/m, not the paper's wall);
    None on the ideal plant: the paper's, :meth:`contact_stiffness`."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    law: LawName
    plant: TuningPlant
    k_e_hat: float | None = Field(None, gt=0.0, description="N/m, the law's k_e_hat")
    gains: dict[str, float]
    provenance: AnyProvenance

    @model_validator(mode="after")
    def _complete(self) -> GainsFile:
        model = GAIN_MODELS[self.law]
        unknown = sorted(set(self.gains) - set(model.model_fields))
        missing = [k for k in model.tuned if k not in self.gains]
        if unknown or missing:
            raise ValueError(f"{self.law}: unknown gains {unknown}, missing gains {missing} "
                             f"(a tuned file carries {list(model.tuned)})")
        if self.plant == "full" and self.k_e_hat is None:
            raise ValueError(f"{self.law}: a full-plant file needs k_e_hat (N/m), the "
                             "stiffness its force gains are in")
        return self

    def model(self) -> LawGains:
        """The gains as the law's model."""
        return law_gains(self.law, self.gains)

    def contact_stiffness(self) -> float:
        """N/m: ``k_e_hat``, or the paper's (HybridParams' default) where the file has none."""
        return HybridParams.k_e_hat if self.k_e_hat is None else self.k_e_hat


def parse_gains_yaml(text: str, source: str = "<text>") -> GainsFile:
    """A tuned-gains file from its YAML text; ConfigError saying what is wrong, with
    ``source`` (the path) in the message."""
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"gains file {source} is not valid YAML: {exc}") from None
    try:
        f = GainsFile.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(f"gains file {source}: {_messages(exc)}") from None
    try:
        f.model()  # the law's own checks, with the file named
    except ConfigError as exc:
        raise ConfigError(f"gains file {source}: {exc}") from None
    return f


def dump_gains_yaml(f: GainsFile) -> str:
    """``f`` as YAML (floats as repr, so loading gives the same numbers; no ``k_e_hat`` line
    where it is None)."""
    pv = f.provenance
    how = (f"tuned on the {f.plant} plant, written by `{pv.command}`"
           if isinstance(pv, Provenance) else f"set by hand for the {f.plant} plant ({pv.source})")
    head = (f"# Gains of {f.law} {how}.\n# Loaded by the controller service (gains_preset "
            f"tuned{' or full' if f.plant == 'full' else ''}, or gains_file); docs/control.md.\n")
    return head + yaml.safe_dump(f.model_dump(mode="json", exclude_none=True), sort_keys=False,
                                 width=96)


def packaged_gains_path(law: str, plant: str) -> Path:
    """The shipped gains file of ``law`` on ``plant`` (it may not exist), the one
    ``tdacm experiment tune --install`` writes."""
    gains_model(law)
    return Path(__file__).with_name(f"{law}_{plant}.yaml")


def packaged_gains(law: str, plant: str) -> GainsFile:
    """The shipped gains file of ``law`` on ``plant``, parsed (package data, as
    :meth:`tdacm.model.params.SimParams.preset` reads its presets); ConfigError where it is
    missing or bad."""
    gains_model(law)
    name = f"{law}_{plant}.yaml"
    try:
        text = resources.files("tdacm.control.gains").joinpath(name).read_text()
    except FileNotFoundError:
        raise ConfigError(f"no shipped gains file {name} (tdacm experiment tune --plant "
                          f"{plant} --install writes it)") from None
    return parse_gains_yaml(text, name)
