"""Reading docker-compose files as plain process stacks, for ``tdacm up``.

Understood: ``services.<name>.command`` (string or list; a leading ``tdacm`` runs this
installation's CLI), ``environment`` (mapping or list), ``depends_on`` (list or mapping),
``restart`` (no, on-failure, always, unless-stopped), ``profiles`` (a service with profiles
starts only when one of them is asked for, as ``docker-compose --profile``), and ``${VAR}`` /
``${VAR:-default}`` / ``$$`` substitution as docker-compose does it, with variables from
``--env-file`` files under the process environment (:func:`substitution_env`).

Our own keys live under ``x-tdacm``. Top level: ``connect``, the endpoint the launcher watches
the bus on, and ``zenoh``, more bus settings for that session (the services' ``zenoh.*`` keys:
``tls_dir``, ``identity``, ``insecure_plaintext`` on a secured deploy). Per service:
``no_restart_in_contact``, ``backoff_s``, ``max_restarts`` and ``nice``, the niceness 0-19
the launcher starts it with (logging and display yield the CPU to the control loop on a small
computer). The compose specification's container keys (image, build, network_mode, ...) are
ignored; any other key (a typo such as ``depend_on``) is an error naming it.
"""

from __future__ import annotations

import difflib
import os
import re
import shlex
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from tdacm.errors import ConfigError

RESTART_POLICIES = ("no", "on-failure", "always", "unless-stopped")
UNDERSTOOD_KEYS = frozenset({"command", "environment", "depends_on", "restart", "profiles",
                             "x-tdacm"})
CONTAINER_KEYS = frozenset({
    # the compose specification's other service keys: a container runtime's business, ignored
    # here; anything else (a typo such as 'depend_on') is an error, not silently dropped
    "annotations", "attach", "blkio_config", "build", "cap_add", "cap_drop", "cgroup",
    "cgroup_parent", "configs", "container_name", "cpu_count", "cpu_percent", "cpu_period",
    "cpu_quota", "cpu_rt_period", "cpu_rt_runtime", "cpu_shares", "cpus", "cpuset",
    "credential_spec", "deploy", "develop", "device_cgroup_rules", "devices", "dns",
    "dns_opt", "dns_search", "domainname", "entrypoint", "env_file", "expose", "extends",
    "external_links", "extra_hosts", "gpus", "group_add", "healthcheck", "hostname", "image",
    "init", "ipc", "isolation", "labels", "links", "logging", "mac_address", "mem_limit",
    "mem_reservation", "mem_swappiness", "memswap_limit", "network_mode", "networks",
    "oom_kill_disable", "oom_score_adj", "pid", "pids_limit", "platform", "ports",
    "privileged", "pull_policy", "read_only", "runtime", "scale", "secrets", "security_opt",
    "shm_size", "stdin_open", "stop_grace_period", "stop_signal", "storage_opt", "sysctls",
    "tmpfs", "tty", "ulimits", "user", "userns_mode", "uts", "volumes", "volumes_from",
    "working_dir"})
TOP_KEYS = frozenset({"services", "version", "name", "networks", "volumes", "configs",
                      "secrets", "include"})
SERVICE_EXT_KEYS = frozenset({"no_restart_in_contact", "backoff_s", "max_restarts", "nice"})
TOP_EXT_KEYS = frozenset({"connect", "zenoh"})


def _unknown(keys: Any, known: frozenset[str], where: str) -> None:
    """Raise ConfigError naming the keys of ``keys`` that are neither ``known`` nor an
    extension (``x-...``), with the closest known key as a hint."""
    bad = sorted(str(k) for k in keys if str(k) not in known and not str(k).startswith("x-"))
    if bad:
        hints = [f"{k!r}" + (f" (did you mean {m[0]!r}?)"
                             if (m := difflib.get_close_matches(k, known, 1)) else "")
                 for k in bad]
        raise ConfigError(f"{where}: unknown key{'s' if len(bad) > 1 else ''} {', '.join(hints)}")
_VAR = re.compile(r"\$\$|\$\{([A-Za-z_][A-Za-z0-9_]*)(?::?-([^}]*))?\}|\$([A-Za-z_][A-Za-z0-9_]*)")


def substitute(text: str, env: dict[str, str]) -> str:
    """docker-compose variable substitution: ``${X}``, ``${X:-default}``, ``${X-default}``, ``$$``."""
    def repl(m: re.Match[str]) -> str:
        if m.group(0) == "$$":
            return "$"
        name = m.group(1) or m.group(3)
        default = m.group(2)
        value = env.get(name)
        if value is None or (value == "" and ":-" in m.group(0)):
            return default if default is not None else ""
        return value
    return _VAR.sub(repl, text)


_ENV_LINE = re.compile(r"(?:export\s+)?([A-Za-z_][A-Za-z0-9_]*)=(.*)")


def read_env_file(path: Path | str) -> dict[str, str]:
    """A docker-compose ``--env-file``: ``KEY=VALUE`` lines (``export`` allowed, the value
    optionally in matching quotes); blank lines and ``#`` comments skipped. Raises
    ConfigError naming the file and line of anything else."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except OSError as exc:
        raise ConfigError(f"cannot read env file {path}: {exc.strerror}") from exc
    out: dict[str, str] = {}
    for i, line in enumerate(lines, 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        m = _ENV_LINE.fullmatch(line)
        if m is None:
            raise ConfigError(f"{path}:{i}: expected KEY=VALUE, got {line!r}")
        value = m.group(2).strip()
        if len(value) >= 2 and value[0] == value[-1] and value[0] in "'\"":
            value = value[1:-1]
        elif " #" in value:  # an unquoted value's trailing comment
            value = value.split(" #", 1)[0].rstrip()
        out[m.group(1)] = value
    return out


def substitution_env(env_files: list[Path] | tuple[Path, ...] = ()) -> dict[str, str]:
    """The variables a compose file is expanded with: the env files' in order, then this
    process's environment over them (docker-compose: the shell wins over ``--env-file``). The
    files only feed the expansion; the services get this environment and their
    ``environment`` key, as the compose specification has it."""
    env: dict[str, str] = {}
    for f in env_files:
        env.update(read_env_file(f))
    env.update(os.environ)
    return env


@dataclass(frozen=True)
class ServiceSpec:
    name: str
    argv: list[str]
    environment: dict[str, str]
    depends_on: list[str]
    restart: str = "no"
    backoff_s: float = 0.5
    max_restarts: int = 10
    no_restart_in_contact: bool = False
    nice: int = 0


@dataclass(frozen=True)
class Stack:
    path: Path
    services: dict[str, ServiceSpec]
    connect: str | None = None
    order: list[str] = field(default_factory=list)
    bus: dict[str, Any] = field(default_factory=dict)  # x-tdacm.zenoh: the launcher's session


def _env_of(raw: Any, where: str) -> dict[str, str]:
    if raw is None:
        return {}
    if isinstance(raw, dict):
        return {str(k): "" if v is None else str(v) for k, v in raw.items()}
    if isinstance(raw, list):
        out = {}
        for item in raw:
            k, _, v = str(item).partition("=")
            out[k] = v
        return out
    raise ConfigError(f"{where}: environment must be a mapping or a list")


def _topological(services: dict[str, ServiceSpec]) -> list[str]:
    order: list[str] = []
    state: dict[str, int] = {}

    def visit(n: str, chain: list[str]) -> None:
        if state.get(n) == 2:
            return
        if state.get(n) == 1:
            raise ConfigError(f"depends_on cycle: {' -> '.join([*chain, n])}")
        state[n] = 1
        for d in services[n].depends_on:
            visit(d, [*chain, n])
        state[n] = 2
        order.append(n)

    for n in services:
        visit(n, [])
    return order


def load_stack(path: Path | str, env: dict[str, str] | None = None,
               profiles: tuple[str, ...] | list[str] = ()) -> Stack:
    """Parse a compose file into a Stack, or raise ConfigError naming the problem. Services
    with ``profiles`` are kept only if one of them is in ``profiles``."""
    path = Path(path)
    env = dict(os.environ if env is None else env)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"cannot read {path}: {exc.strerror}") from exc
    try:
        doc = yaml.safe_load(substitute(text, env))
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path} is not valid YAML: {exc}") from exc
    if not isinstance(doc, dict) or not isinstance(doc.get("services"), dict) or not doc["services"]:
        raise ConfigError(f"{path}: expected a 'services' mapping with at least one service")
    _unknown(doc, TOP_KEYS, str(path))
    top = doc.get("x-tdacm") or {}
    if not isinstance(top, dict):
        raise ConfigError(f"{path}: x-tdacm must be a mapping")
    _unknown(top, TOP_EXT_KEYS, f"{path}: x-tdacm")
    services: dict[str, ServiceSpec] = {}
    for name, raw in doc["services"].items():
        where = f"{path}: service {name!r}"
        if not isinstance(raw, dict) or "command" not in raw:
            raise ConfigError(f"{where}: needs a 'command'")
        _unknown(raw, UNDERSTOOD_KEYS | CONTAINER_KEYS, where)
        wanted = raw.get("profiles") or []
        if not isinstance(wanted, list):
            raise ConfigError(f"{where}: profiles must be a list")
        if wanted and not set(map(str, wanted)) & set(profiles):
            continue
        cmd = raw["command"]
        argv = shlex.split(cmd) if isinstance(cmd, str) else [str(c) for c in cmd]
        if not argv:
            raise ConfigError(f"{where}: empty command")
        deps_raw = raw.get("depends_on") or []
        deps = list(deps_raw.keys()) if isinstance(deps_raw, dict) else [str(d) for d in deps_raw]
        restart_raw = raw.get("restart", "no")
        restart = "no" if restart_raw is False else str(restart_raw)  # YAML 1.1 reads no as false
        if restart not in RESTART_POLICIES:
            raise ConfigError(f"{where}: restart must be one of {RESTART_POLICIES}, got {restart!r}")
        ext = raw.get("x-tdacm") or {}
        if not isinstance(ext, dict):
            raise ConfigError(f"{where}: x-tdacm must be a mapping")
        _unknown(ext, SERVICE_EXT_KEYS, f"{where}: x-tdacm")
        nice = int(ext.get("nice", 0))
        if not 0 <= nice <= 19:
            raise ConfigError(f"{where}: x-tdacm.nice must be 0..19, got {nice}")
        services[name] = ServiceSpec(
            name=name, argv=argv, environment=_env_of(raw.get("environment"), where),
            depends_on=deps, restart=restart, backoff_s=float(ext.get("backoff_s", 0.5)),
            max_restarts=int(ext.get("max_restarts", 10)),
            no_restart_in_contact=bool(ext.get("no_restart_in_contact", False)), nice=nice)
    for s in services.values():
        for d in s.depends_on:
            if d not in services:
                raise ConfigError(f"{path}: service {s.name!r} depends on unknown {d!r}")
    bus = top.get("zenoh") or {}
    if not isinstance(bus, dict):
        raise ConfigError(f"{path}: x-tdacm.zenoh must be a mapping of bus settings")
    return Stack(path=path, services=services, connect=top.get("connect"),
                 order=_topological(services), bus=bus)
