"""How a session finds its certificate (``zenoh.tls_dir`` + ``zenoh.identity``), and the explicit,
logged plaintext opt-out (``zenoh.insecure_plaintext``), read back from the Zenoh config."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import pytest

from services.cli.certs import generate
from services.runtime.bus import zenoh_config
from services.runtime.service import Service
from services.runtime.settings import ServiceSettings, ZenohSettings, load_settings
from tdacm.errors import ConfigError

REPO = Path(__file__).resolve().parents[2]


def _get(cfg: object, key: str) -> object:
    return json.loads(cfg.get_json(key))  # type: ignore[attr-defined]


def test_a_service_presents_the_certificate_of_its_instance_name(tmp_path: Path) -> None:
    generate(tmp_path, ["127.0.0.1"], identities=("controller", "safety"))
    settings = load_settings(ServiceSettings, overrides=[f"zenoh.tls_dir={tmp_path}",
                                                        "zenoh.connect=['tls/127.0.0.1:7447']"])

    class Controller(Service[ServiceSettings]):
        name = "controller"

    svc = Controller(settings)
    assert svc.settings.zenoh.identity == "controller"
    cfg = zenoh_config(svc.settings.zenoh)
    assert _get(cfg, "transport/link/tls/connect_certificate") == str(tmp_path / "controller.pem")
    assert _get(cfg, "transport/link/tls/connect_private_key") == str(tmp_path / "controller.key")
    assert _get(cfg, "transport/link/tls/root_ca_certificate") == str(tmp_path / "ca.pem")
    assert _get(cfg, "transport/link/tls/enable_mtls") is True
    # --set instance=safety (or zenoh.identity) picks another certificate of the same directory
    other = Controller(settings.model_copy(update={"instance": "safety"}))
    assert _get(zenoh_config(other.settings.zenoh),
                "transport/link/tls/connect_certificate") == str(tmp_path / "safety.pem")


def test_a_missing_certificate_is_a_configuration_error(tmp_path: Path) -> None:
    generate(tmp_path, ["127.0.0.1"], identities=("controller",))
    z = ZenohSettings(tls_dir=tmp_path, identity="vision")
    with pytest.raises(ConfigError, match=r"no certificate for identity 'vision'.*vision\.pem"):
        zenoh_config(z)
    with pytest.raises(ConfigError, match=r"no zenoh\.identity"):
        zenoh_config(ZenohSettings(tls_dir=tmp_path))


def test_plaintext_is_an_explicit_logged_opt_out(tmp_path: Path,
                                                 caplog: pytest.LogCaptureFixture) -> None:
    z = ZenohSettings(mode="router", connect=["tls/10.0.0.2:7448"], listen=["tls/127.0.0.1:7447"],
                      tls_dir=tmp_path, identity="aircraft-router", insecure_plaintext=True,
                      config_file=REPO / "deploy" / "secure" / "aircraft-router.json5")
    with caplog.at_level(logging.WARNING, logger="services.runtime.bus_config"):
        cfg = zenoh_config(z)  # no certificate is looked for: there are none in tmp_path
    assert _get(cfg, "connect/endpoints") == ["tcp/10.0.0.2:7448"]
    assert _get(cfg, "listen/endpoints") == ["tcp/127.0.0.1:7447"]
    assert _get(cfg, "access_control/enabled") is False
    text = caplog.text
    assert "INSECURE PLAINTEXT BUS" in text
    assert "non-loopback endpoints ['tcp/10.0.0.2:7448']" in text
    # without the opt-out the same settings keep TLS and the ACL (and need the certificate)
    with pytest.raises(ConfigError, match="no certificate for identity 'aircraft-router'"):
        zenoh_config(z.model_copy(update={"insecure_plaintext": False}))
