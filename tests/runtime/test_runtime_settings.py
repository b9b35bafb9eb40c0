"""Settings: defaults, file, TDACM_SET and --set precedence, and clear errors."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import Field

from services.runtime.settings import ServiceSettings, load_settings, parse_override
from tdacm.errors import ConfigError


class DemoSettings(ServiceSettings):
    rate_hz: float = Field(100.0, gt=0)
    name: str = "x"


def test_defaults_are_loopback_without_multicast() -> None:
    s = load_settings(DemoSettings, environ={})
    assert s.zenoh.connect == ["tcp/127.0.0.1:7447"]
    assert s.zenoh.multicast_scouting is False
    assert s.zenoh.listen == []


def test_precedence_file_env_set(tmp_path: Path) -> None:
    cfg = tmp_path / "c.yaml"
    cfg.write_text("rate_hz: 10\nname: file\nzenoh:\n  connect: ['tcp/127.0.0.1:1']\n")
    s = load_settings(DemoSettings, cfg, ["name=cli"], environ={"TDACM_SET": "rate_hz=20;name=env"})
    assert (s.rate_hz, s.name, s.zenoh.connect) == (20.0, "cli", ["tcp/127.0.0.1:1"])
    # a partial section keeps the section's other defaults
    assert s.zenoh.mode == "client"


@pytest.mark.parametrize("override, fragment", [
    ("nosuch=1", "unknown key 'nosuch'"),
    ("zenoh.nosuch=1", "unknown key 'zenoh.nosuch'"),
    ("rate_hz=-3", "rate_hz: Input should be greater than 0"),
    ("rate_hz=fast", "rate_hz"),
    ("zenoh.mode=satellite", "zenoh.mode"),
])
def test_bad_overrides_name_the_key(override: str, fragment: str) -> None:
    with pytest.raises(ConfigError, match=fragment):
        load_settings(DemoSettings, overrides=[override], environ={})


def test_override_syntax_and_files(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="expected key=value"):
        parse_override("rate_hz")
    with pytest.raises(ConfigError, match="cannot read config"):
        load_settings(DemoSettings, tmp_path / "missing.yaml", environ={})
    bad = tmp_path / "bad.yaml"
    bad.write_text("- a\n- b\n")
    with pytest.raises(ConfigError, match="expected a mapping"):
        load_settings(DemoSettings, bad, environ={})
    assert parse_override("zenoh.connect=['tcp/127.0.0.1:5']") == (
        ["zenoh", "connect"], ["tcp/127.0.0.1:5"])
