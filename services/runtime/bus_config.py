"""The Zenoh session config built from :class:`~services.runtime.settings.ZenohSettings`: mode,
scouting (multicast off unless asked for), TLS and the logged plaintext opt-out, endpoints.
Re-exported by :mod:`services.runtime.bus`.
"""

from __future__ import annotations

import json
import logging

import zenoh

from services.runtime.settings import ZenohSettings

log = logging.getLogger(__name__)


def zenoh_config(z: ZenohSettings) -> zenoh.Config:
    """A Zenoh config from settings; multicast scouting stays off unless asked for."""
    cfg = zenoh.Config.from_file(str(z.config_file)) if z.config_file else zenoh.Config()
    cfg.insert_json5("mode", json.dumps(z.mode))
    cfg.insert_json5("scouting/multicast/enabled", json.dumps(z.multicast_scouting))
    cfg.insert_json5("scouting/gossip/enabled", json.dumps(z.gossip))
    cfg.insert_json5("timestamping/enabled", json.dumps({"router": True, "peer": z.timestamping,
                                                        "client": z.timestamping}))
    # publishers drop rather than block (Publisher): a reader that lags gets this much queue
    # on its link before it loses samples, and no other reader ever waits for it
    for prio in ("data_high", "data", "data_low"):
        cfg.insert_json5(f"transport/link/tx/queue/size/{prio}", str(z.tx_queue_batches))
    tls = z.resolved_tls()
    if tls is not None:
        for name, value in (("root_ca_certificate", tls.root_ca),
                            ("listen_certificate", tls.cert), ("listen_private_key", tls.key),
                            ("connect_certificate", tls.cert), ("connect_private_key", tls.key)):
            cfg.insert_json5(f"transport/link/tls/{name}", json.dumps(str(value)))
        cfg.insert_json5("transport/link/tls/enable_mtls", json.dumps(tls.mtls))
    connect, listen = list(z.connect), list(z.listen)
    if z.insecure_plaintext:
        connect, listen = _plaintext(connect), _plaintext(listen)
        # the routers' access control names certificate identities, which plaintext has none of
        cfg.insert_json5("access_control/enabled", "false")
        log.warning("INSECURE PLAINTEXT BUS (zenoh.insecure_plaintext): no encryption, no "
                    "authentication, no access control; connect %s, listen %s", connect, listen)
        wide = [e for e in connect + listen if not _loopback(e)]
        if wide:
            log.warning("INSECURE PLAINTEXT on non-loopback endpoints %s: anyone on that "
                        "network can read the bus and command the aircraft", wide)
    if connect:
        cfg.insert_json5("connect/endpoints", json.dumps(connect))
    if listen:
        cfg.insert_json5("listen/endpoints", json.dumps(listen))
    elif z.mode != "router":
        cfg.insert_json5("listen/endpoints", "[]")  # a client or peer listens nowhere by default
    return cfg


def _plaintext(endpoints: list[str]) -> list[str]:
    """``tls/host:port`` -> ``tcp/host:port`` (TLS link options after ``#`` are dropped)."""
    return ["tcp/" + e[4:].split("#")[0] if e.startswith("tls/") else e for e in endpoints]


def _loopback(endpoint: str) -> bool:
    host = endpoint.partition("/")[2].rpartition(":")[0].strip("[]")
    return host in ("localhost", "::1") or host.startswith("127.")


def open_session(z: ZenohSettings) -> zenoh.Session:
    return zenoh.open(zenoh_config(z))
