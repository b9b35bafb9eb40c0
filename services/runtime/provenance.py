"""What a process is and how it is set up, for a log to explain itself (issue 20, item 6).

Every service answers the Zenoh query ``tdacm/<robot>/@settings/<instance>`` with its
*settings record*: a JSON object with the service's name, its instance, its effective settings
(pydantic ``model_dump``, secrets redacted), the package version and the git revision of the code
it runs. The key starts with ``@`` so that no ``tdacm/<robot>/**`` subscription or query (the
recorder's topics, the bridges, the bus tools) ever matches it; a queryable answers whoever asks
when they ask, so a recorder started after a service still gets its record (it asks on the
service's liveliness token, services/recorder/settings_log.py).

Secrets: a setting whose name says it holds one (``password``, ``secret``, ``token``, ...) and
is not a path, or whose type is pydantic's ``SecretStr``/``SecretBytes``, is written as
:data:`REDACTED`. Paths to key files (``zenoh.tls.key``, ``signing_key_file``) are kept: they
say which key was used without holding it.
"""

from __future__ import annotations

import functools
import json
import logging
import os
import platform
import re
import subprocess
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any

from pydantic import BaseModel, SecretBytes, SecretStr

log = logging.getLogger(__name__)

REPO = Path(__file__).resolve().parents[2]
PACKAGE = "tdacm"
SETTINGS_CHUNK = "@settings"
META_SETTINGS_PREFIX = "tdacm.settings."
"""MCAP metadata name of an instance's settings record: this prefix + the instance."""
REDACTED = "<redacted>"
RECORD_VERSION = "1"
SECRET_NAME = re.compile(
    r"(password|passwd|passphrase|secret|token|credential|api_?key|"
    r"private_key|key_material)",
    re.IGNORECASE,
)
"""Setting names that hold secrets (matched anywhere in the leaf's name)."""


def settings_key(robot: str, instance: str) -> str:
    """The key of ``instance``'s settings queryable (``*`` for every instance of ``robot``)."""
    return f"tdacm/{robot}/{SETTINGS_CHUNK}/{instance}"


@functools.cache
def package_version() -> str:
    """The installed distribution's version, or ``unknown`` (a checkout never installed)."""
    try:
        return importlib_metadata.version(PACKAGE)
    except importlib_metadata.PackageNotFoundError:
        return "unknown"


def _installed_revision() -> str | None:
    """The commit pip recorded for a VCS install (PEP 610 ``direct_url.json``), if any."""
    try:
        text = importlib_metadata.distribution(PACKAGE).read_text("direct_url.json")
    except importlib_metadata.PackageNotFoundError:
        return None
    if not text:
        return None
    try:
        commit = json.loads(text).get("vcs_info", {}).get("commit_id")
    except (ValueError, AttributeError):
        return None
    return str(commit) if commit else None


@functools.cache
def git_revision(repo: Path = REPO) -> str:
    """``<sha>`` or ``<sha>-dirty`` of the checkout this code runs from; for an installed
    wheel (no checkout of its own) the commit pip recorded, else ``unknown``. Never raises:
    a missing git, a directory that is not a repository or one that belongs to some other
    project (a wheel inside a user's repository) are all ``unknown``."""

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", *args], cwd=repo, capture_output=True, text=True, timeout=5, check=True
        ).stdout.strip()

    try:
        if Path(git("rev-parse", "--show-toplevel")).resolve() == repo.resolve():
            dirty = git("status", "--porcelain", "--untracked-files=no")
            return git("rev-parse", "HEAD") + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return _installed_revision() or "unknown"


def _is_path_field(annotation: Any) -> bool:
    if annotation is Path:
        return True
    return Path in getattr(annotation, "__args__", ())


def redacted(model: BaseModel) -> dict[str, Any]:
    """``model.model_dump(mode="json")`` with secret leaves replaced by :data:`REDACTED`."""

    def walk(m: BaseModel, values: dict[str, Any]) -> dict[str, Any]:
        out = dict(values)
        for name, info in type(m).model_fields.items():
            if name not in out:
                continue
            value = getattr(m, name)
            if isinstance(value, BaseModel):
                out[name] = walk(value, out[name])
            elif isinstance(value, SecretStr | SecretBytes) or (
                value not in (None, "") and SECRET_NAME.search(name) and not _is_path_field(info.annotation)
            ):
                out[name] = REDACTED
        return out

    return walk(model, model.model_dump(mode="json"))


def settings_record(service: str, instance: str, settings: BaseModel) -> dict[str, Any]:
    """The record a service answers its settings query with (module docstring)."""
    return {
        "record_version": RECORD_VERSION,
        "service": service,
        "instance": instance,
        "settings_type": type(settings).__name__,
        "settings": redacted(settings),
        "tdacm_version": package_version(),
        "git_revision": git_revision(),
        "host": platform.node(),
        "pid": os.getpid(),
    }


def declare_settings_queryable(session: Any, robot: str, record: dict[str, Any]) -> Any:
    """Answer ``settings_key(robot, instance)`` with ``record`` as JSON; returns the
    queryable (keep it: it is undeclared with the session)."""
    payload = json.dumps(record, sort_keys=True).encode()
    key = settings_key(robot, str(record["instance"]))

    def reply(query: Any) -> None:
        try:
            query.reply(key, payload, encoding="application/json")
        except Exception as exc:  # a lost reply costs a log its record, never the service
            log.warning("settings query %s: no reply sent (%s)", key, exc)

    return session.declare_queryable(key, reply)


def answer_settings(session: Any, robot: str, service: str, svc: Any) -> Any:
    """:func:`declare_settings_queryable` of a running service ``svc`` (its ``instance`` and
    ``settings``), before its liveliness token: a recorder asks when the token appears."""
    return declare_settings_queryable(session, robot, settings_record(service, svc.instance, svc.settings))


def record_from_payload(data: bytes) -> dict[str, Any] | None:
    """A settings record from a reply's payload, or None when it is not one."""
    try:
        rec = json.loads(data)
    except (ValueError, UnicodeDecodeError):
        return None
    if (
        not isinstance(rec, dict)
        or not isinstance(rec.get("settings"), dict)
        or not (isinstance(rec.get("instance"), str) and isinstance(rec.get("service"), str))
    ):
        return None
    return rec


def metadata_of(rec: dict[str, Any]) -> dict[str, str]:
    """An MCAP metadata map (str -> str) of a settings record: the settings as one JSON value
    (``settings_json``), the other fields as text."""
    out = {k: str(v) for k, v in rec.items() if k != "settings"}
    out["settings_json"] = json.dumps(rec["settings"], sort_keys=True)
    return out


def settings_from_metadata(meta: dict[str, str]) -> dict[str, Any]:
    """The settings (a JSON object) of a ``tdacm.settings.<instance>`` metadata record;
    KeyError or ValueError when it is not one."""
    value = json.loads(meta["settings_json"])
    if not isinstance(value, dict):
        raise ValueError("settings_json is not a JSON object")
    return value


def recorded_services(metadata: dict[str, dict[str, str]]) -> dict[str, dict[str, str]]:
    """A log's settings records by instance (empty for a log recorded before them)."""
    n = len(META_SETTINGS_PREFIX)
    return {name[n:]: m for name, m in metadata.items() if name.startswith(META_SETTINGS_PREFIX)}
