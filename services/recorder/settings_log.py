"""The recorder's collection of settings records (services/runtime/provenance.py).

The recorder watches the liveliness tokens ``tdacm/<robot>/@live/<instance>`` with their history
(services already up when it starts) and, for each token that appears, asks
``tdacm/<robot>/@settings/<instance>``. Every service declares that queryable before its token,
so the answer is there when the token is. A record becomes the MCAP metadata record
``tdacm.settings.<instance>`` (:func:`metadata_of`); a service that restarts with other settings
gets a second record of the same name, later in the file (readers keep the last). Tokens arrive
on a Zenoh thread and only queue the instance; the queries are sent and their replies read on
the recorder's loop (:meth:`SettingsCollector.poll`), nothing blocks a Zenoh callback.

Counters: ``settings_records`` (written), ``settings_missing`` (a token whose query got no
answer in ``QUERY_TIMEOUT_S``: a process of another version, or a foreign one),
``settings_bad`` (an answer that is not a settings record).
"""

from __future__ import annotations

import collections
import json
import logging
import threading
import time
from collections.abc import Callable
from typing import Any

import zenoh

from services.runtime.provenance import (
    META_SETTINGS_PREFIX,
    SETTINGS_CHUNK,
    metadata_of,
    record_from_payload,
)

log = logging.getLogger(__name__)

QUERY_TIMEOUT_S = 5.0


class SettingsCollector:
    """Asks each live instance of ``robot`` (``*``: every robot) for its settings record and
    hands new or changed ones to ``on_record(metadata_name, metadata)``."""

    def __init__(
        self,
        session: zenoh.Session,
        robot: str,
        on_record: Callable[[str, dict[str, str]], None],
        count: Callable[[str], None],
    ) -> None:
        self._session = session
        self._robot = robot
        self._on_record = on_record
        self._count = count
        self._lock = threading.Lock()
        self._new: collections.deque[tuple[str, str]] = collections.deque()
        self._pending: list[tuple[str, float, Any]] = []
        self._seen: dict[str, str] = {}  # metadata name -> its JSON, to skip an unchanged one
        self._sub = session.liveliness().declare_subscriber(
            f"tdacm/{robot}/@live/*", self._on_token, history=True
        )

    def _on_token(self, sample: zenoh.Sample) -> None:
        if sample.kind != zenoh.SampleKind.PUT:
            return
        parts = str(sample.key_expr).split("/")  # tdacm/<robot>/@live/<instance>
        if len(parts) == 4:
            with self._lock:
                self._new.append((parts[1], parts[3]))

    def poll(self) -> None:
        """Send the queries of new tokens, read the replies that came; on the loop thread."""
        now = time.monotonic()
        with self._lock:
            new = list(self._new)
            self._new.clear()
        for robot, instance in new:
            key = f"tdacm/{robot}/{SETTINGS_CHUNK}/{instance}"
            rx = self._session.get(key, timeout=QUERY_TIMEOUT_S)
            self._pending.append((key, now + QUERY_TIMEOUT_S + 1.0, rx))
        still: list[tuple[str, float, Any]] = []
        for key, deadline, rx in self._pending:
            got, done = self._drain(rx)
            if done or got:
                continue
            if now > deadline:
                self._count("settings_missing")
                log.warning("no settings record from %s (a process of another version?)", key)
                continue
            still.append((key, deadline, rx))
        self._pending = still

    def _drain(self, rx: Any) -> tuple[bool, bool]:
        """Handle the replies received so far: (any record handled, the query finished)."""
        got = False
        while True:
            try:
                reply = rx.try_recv()
            except Exception:  # the channel is closed: every reply is in
                return got, True
            if reply is None:
                return got, False
            if reply.ok is None:
                self._count("settings_bad")
                continue
            rec = record_from_payload(reply.ok.payload.to_bytes())
            if rec is None:
                self._count("settings_bad")
                continue
            got = True
            name = META_SETTINGS_PREFIX + rec["instance"]
            text = json.dumps(rec["settings"], sort_keys=True)
            if self._seen.get(name) == text:
                continue  # the same settings again (a reconnect, a restart unchanged)
            self._seen[name] = text
            self._on_record(name, metadata_of(rec))
            self._count("settings_records")

    def close(self) -> None:
        self._sub.undeclare()
