"""Service settings: one pydantic model per service, loaded from defaults, a file and overrides.

Precedence, lowest first: the model's defaults, ``--config FILE`` (YAML), the ``TDACM_SET``
environment variable (``key=value`` pairs separated by ``;``, for launchers and containers), then
each ``--set key=value`` argument. Keys are dotted (``zenoh.connect``); values are parsed as YAML,
so ``--set rate_hz=500`` is a number and ``--set zenoh.connect='["tcp/127.0.0.1:7447"]'`` a list.
An unknown key or a wrong type is a :class:`~tdacm.errors.ConfigError` at start-up.
"""

from __future__ import annotations

import copy
import json
import os
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, TypeVar, get_args

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from tdacm.errors import ConfigError

ENV_OVERRIDES = "TDACM_SET"


class TlsSettings(BaseModel):
    """Certificates for ``tls/`` endpoints (PEM paths). Mutual TLS unless ``mtls`` is false."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    root_ca: Path = Field(description="CA that signs every peer of the deployment")
    cert: Path = Field(description="this process's certificate (its CN is its identity in the ACL)")
    key: Path = Field(description="this process's private key")
    mtls: bool = Field(True, description="present this certificate too (mutual TLS); the "
                       "routers of a secured deploy refuse a client without one")


class ZenohSettings(BaseModel):
    """How a service joins the bus. Loopback and no multicast scouting by default."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    mode: Literal["client", "peer", "router"] = Field(
        "client", description="Zenoh session mode: a client of the stack's router (services), "
        "a peer, or the router itself")
    connect: list[str] = Field(default_factory=lambda: ["tcp/127.0.0.1:7447"],
                               description="endpoints to connect to (the router's)")
    listen: list[str] = Field(default_factory=list,
                              description="endpoints to listen on (the router: its port)")
    multicast_scouting: bool = Field(False, description="Zenoh multicast scouting (UDP "
                                     "224.0.0.224:7446): off, the endpoints are explicit")
    gossip: bool = Field(False, description="Zenoh gossip scouting: peers that share an entry "
                         "point find each other (no multicast involved)")
    timestamping: bool = Field(True, description="the session stamps what it puts (Zenoh HLC "
                               "timestamps, which the recorder keeps)")
    tx_queue_batches: int = Field(
        16, ge=1, le=16, description="batches (64 KB) per data-priority queue of each link: the "
        "slack a slow reader gets before its samples are dropped (Zenoh: default 2, at most 16)")
    recovery_cache: int = Field(
        2048, ge=0, le=1 << 20, description="samples each publisher keeps (a Zenoh advanced "
        "publisher's cache: about 2 s of a 1 kHz stream) from which a recorder that lost some "
        "in transport fetches them again; 0: plain publishers, nothing kept")
    tls: TlsSettings | None = Field(None, description="explicit certificate paths for tls/ "
                                    "endpoints; default: those of `identity` in `tls_dir`")
    tls_dir: Path | None = Field(
        None, description="certificates from `tdacm certs generate`: ca.pem and <identity>.pem/"
        ".key (mutual TLS); used when `tls` is not set")
    identity: str | None = Field(
        None, pattern=r"^[A-Za-z0-9_.\-]+$", description="certificate identity (its common "
        "name, which the routers' access control names) for `tls_dir`; default: the service's "
        "instance name")
    insecure_plaintext: bool = Field(
        False, description="explicit opt-out of a secured deploy: tls/ endpoints become tcp/, no "
        "certificates, access control off. Logged as a warning by every process that uses it")
    config_file: Path | None = Field(
        None, description="a full Zenoh JSON5 config (TLS, access control); fields above override it"
    )

    def resolved_tls(self) -> TlsSettings | None:
        """The certificates this session presents: ``tls``, else those of ``identity`` in
        ``tls_dir``, else None. Missing files are a ConfigError (no silent fallback)."""
        if self.insecure_plaintext:
            return None
        if self.tls is not None or self.tls_dir is None:
            return self.tls
        if not self.identity:
            raise ConfigError("zenoh.tls_dir is set but no zenoh.identity (certificate name)")
        d = Path(self.tls_dir)
        tls = TlsSettings(root_ca=d / "ca.pem", cert=d / f"{self.identity}.pem",
                          key=d / f"{self.identity}.key")
        missing = [str(p) for p in (tls.root_ca, tls.cert, tls.key) if not p.is_file()]
        if missing:
            raise ConfigError(f"no certificate for identity {self.identity!r}: missing "
                              f"{', '.join(missing)} (tdacm certs generate {d})")
        return tls


class GuardSettings(BaseModel):
    """Input guards of every subscription (services/runtime/bus.py; docs/safety.md, "Input
    guards"). Sizes in bytes, times in seconds of the subscriber's monotonic clock."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    payload_cap_bytes: int = Field(
        256 * 1024, ge=64, description="largest payload of a type without a cap of its own "
        "(bus.TYPE_PAYLOAD_CAPS: images 16 MiB, health 1 MiB); a larger one is dropped before "
        "it is copied or decoded (counted: oversized)")
    payload_caps: dict[str, int] = Field(
        default_factory=dict, description="relative topic glob (fnmatch) -> cap in bytes; "
        "first match wins, over the type's default")
    newer_only_rewind_s: float = Field(
        1.0, ge=0.0, description="newer-only inputs (command topics): a stamp this much older "
        "than the newest accepted one on the topic is refused (stale or replayed)")
    newer_only_resync_after_s: float = Field(
        2.0, gt=0.0, description="newer-only inputs: after this long with nothing accepted, "
        "the next sample is accepted whatever its stamp (a restarted publisher on a new time "
        "base), counted as newer_only_resyncs")
    handler_error_threshold: int = Field(
        10, ge=1, description="handler exceptions within handler_error_window_s that raise "
        "the handler_errors_repeated fault (a trip fault of the supervisor)")
    handler_error_window_s: float = Field(1.0, gt=0.0, description="s: the window of "
                                          "handler_error_threshold")


class ServiceSettings(BaseModel):
    """Settings every service has. Subclass it and add the service's own fields."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    robot: str = Field("acm1", pattern=r"^[A-Za-z0-9_\-]+$", description="key prefix tdacm/<robot>")
    instance: str | None = Field(None, description="liveliness/health name; default: service name")
    zenoh: ZenohSettings = Field(default_factory=ZenohSettings)
    guards: GuardSettings = Field(default_factory=GuardSettings)
    clock: Literal["wall", "sim"] = Field("wall", description="wall time, or the sim `clock` topic")
    health_period_s: float = Field(1.0, gt=0.0, le=60.0,
                                   description="s between two health/<instance> messages")
    trim_period_s: float = Field(
        10.0, ge=0.0, description="s: give the heap's free pages back to the OS this often "
        "(glibc malloc_trim, services/runtime/memory.py; 0: never). A burst the process "
        "absorbed (a backlog after it was descheduled) otherwise stays in its RSS for good")
    log_level: Literal["DEBUG", "INFO", "WARNING", "ERROR"] = Field(
        "INFO", description="the service's log threshold (stderr)")


S = TypeVar("S", bound=ServiceSettings)


def parse_override(item: str) -> tuple[list[str], Any]:
    """``"a.b=1"`` -> (["a", "b"], 1). The value is parsed as YAML."""
    key, sep, raw = item.partition("=")
    if not sep or not key.strip():
        raise ConfigError(f"expected key=value in override, got {item!r}")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError as exc:
        raise ConfigError(f"override {item!r}: value is not valid YAML ({exc})") from exc
    return key.strip().split("."), value


def _apply(tree: dict[str, Any], path: list[str], value: Any) -> None:
    node = tree
    for part in path[:-1]:
        child = node.get(part)
        if child is None:  # an optional section that is unset: start it
            child = node[part] = {}
        if not isinstance(child, dict):
            raise ConfigError(f"cannot set {'.'.join(path)}: {part} is not a section")
        node = child
    node[path[-1]] = value


def _merge(base: dict[str, Any], update: dict[str, Any]) -> None:
    for k, v in update.items():
        if isinstance(v, dict) and isinstance(base.get(k), dict):
            _merge(base[k], v)
        else:
            base[k] = v


def load_settings(
    model: type[S],
    config: Path | str | None = None,
    overrides: list[str] | None = None,
    environ: dict[str, str] | None = None,
    base: dict[str, Any] | None = None,
) -> S:
    """Build ``model`` from a YAML file and overrides, or raise ConfigError saying what is wrong.
    ``base``: complete settings to start from instead of the defaults (a log's recorded ones)."""
    try:  # start from the defaults, so a partial section keeps its other defaults
        tree: dict[str, Any] = (copy.deepcopy(base) if base is not None
                                else model().model_dump(mode="python"))
    except ValidationError:
        tree = {}
    if config is not None:
        path = Path(config)
        try:
            loaded = yaml.safe_load(path.read_text())
        except OSError as exc:
            raise ConfigError(f"cannot read config {path}: {exc.strerror}") from exc
        except yaml.YAMLError as exc:
            raise ConfigError(f"config {path} is not valid YAML: {exc}") from exc
        if loaded is not None and not isinstance(loaded, dict):
            raise ConfigError(f"config {path}: expected a mapping, got {type(loaded).__name__}")
        _merge(tree, loaded or {})
    env = os.environ if environ is None else environ
    items = [s for s in env.get(ENV_OVERRIDES, "").split(";") if s.strip()]
    items += overrides or []
    for item in items:
        path_parts, value = parse_override(item)
        _apply(tree, path_parts, value)
    try:
        return model.model_validate(tree)
    except ValidationError as exc:
        lines = []
        for err in exc.errors():
            loc = ".".join(str(p) for p in err["loc"]) or "<root>"
            if err["type"] == "extra_forbidden":
                lines.append(f"unknown key {loc!r}")
            else:
                lines.append(f"{loc}: {err['msg']} (got {err.get('input')!r})")
        raise ConfigError(f"invalid {model.__name__}: " + "; ".join(lines)) from None


@dataclass(frozen=True)
class SettingInfo:
    """One leaf setting: its dotted key, the value in effect, the model's default
    (:data:`REQUIRED` where the model has none) and the field's description ('' if none)."""

    key: str
    value: Any
    default: Any
    description: str


REQUIRED = "<required>"
"""The default shown for a setting the model cannot default (it must be given)."""


def _nested_model(annotation: Any) -> type[BaseModel] | None:
    """The settings section an annotation holds (``Section`` or ``Section | None``), or None."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    models = [a for a in get_args(annotation) if isinstance(a, type) and issubclass(a, BaseModel)]
    return models[0] if len(models) == 1 else None


def describe_settings(settings: BaseModel) -> list[SettingInfo]:
    """Every leaf setting of ``settings`` in field order, sections flattened to dotted keys
    (``zenoh.connect``); a section that is None in effect is one entry."""
    try:
        defaults: Any = type(settings)().model_dump(mode="json")
    except ValidationError:
        defaults = {}
    out: list[SettingInfo] = []

    def walk(model: type[BaseModel], values: Any, dflt: Any, prefix: str) -> None:
        for name, info in model.model_fields.items():
            key, value = prefix + name, values.get(name)
            d = dflt.get(name, REQUIRED) if isinstance(dflt, dict) else REQUIRED
            section = _nested_model(info.annotation)
            if section is not None and isinstance(value, dict):
                walk(section, value, d if isinstance(d, dict) else {}, key + ".")
                continue
            out.append(SettingInfo(key, value, d, " ".join((info.description or "").split())))

    walk(type(settings), settings.model_dump(mode="json"), defaults, "")
    return out


def settings_table(settings: BaseModel, width: int = 100) -> str:
    """:func:`describe_settings` as text: a line per key with its value, the default where
    the value differs from it (``default ...``), and the description wrapped beneath."""
    lines = []
    for s in describe_settings(settings):
        head = f"{s.key} = {json.dumps(s.value)}"
        if s.value != s.default:
            head += f"    (default {json.dumps(s.default)})"
        lines.append(head)
        if s.description:
            lines += textwrap.wrap(s.description, width, initial_indent="    ",
                                   subsequent_indent="    ")
    return "\n".join(lines)
