"""The pre-flight side of the CLI: ``tdacm up --check``, strict compose keys, ``--print-settings``
with defaults and descriptions, ``tdacm run --help`` listing the services, ``tdacm --version``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from services.cli import main as cli_main
from services.cli import run as cli_run
from services.cli.compose import load_stack
from services.cli.stackcheck import check_stack
from services.cli.up import main as up_main
from services.runtime.settings import describe_settings, settings_table
from services.safety.service import SafetySettings
from tdacm.errors import ConfigError
from tests.support.procs import REPO

DEPLOY = REPO / "deploy"


@pytest.mark.parametrize("name", ["sim.yaml", "hil.yaml", "ground.yaml"])
def test_the_shipped_stacks_pass_the_check(name: str, monkeypatch: pytest.MonkeyPatch,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(REPO)  # the configs are relative to where the stack is started
    assert up_main([str(DEPLOY / name), "--check"]) == 0, capsys.readouterr().out
    out = capsys.readouterr().out
    assert "all valid" in out and "BAD" not in out


def test_the_aircraft_check_names_what_the_machine_lacks(monkeypatch: pytest.MonkeyPatch) -> None:
    """Off the aircraft the ODrive endpoints file is not there: the check says so by service,
    with the path, instead of a start that fails in the air."""
    monkeypatch.chdir(REPO)
    monkeypatch.setenv("TDACM_ODRIVE_FLAT_JSON", "/nonexistent/flat_endpoints.json")
    bad = {r.name: r.detail for r in check_stack(DEPLOY / "aircraft.yaml") if not r.ok}
    assert list(bad) == ["tendons"]
    assert "/nonexistent/flat_endpoints.json" in bad["tendons"]


def _write(tmp_path: Path, services: str) -> Path:
    p = tmp_path / "stack.yaml"
    p.write_text("services:\n" + services)
    return p


def test_an_unknown_compose_key_is_an_error_with_a_hint(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    p = _write(tmp_path, "  router:\n    command: tdacm run router\n"
                         "  sim:\n    command: tdacm run sim\n    depend_on: [router]\n")
    with pytest.raises(ConfigError, match=r"unknown key 'depend_on' \(did you mean 'depends_on'"):
        load_stack(p)
    assert up_main([str(p), "--check"]) == 2
    assert "depend_on" in capsys.readouterr().out
    p = _write(tmp_path, "  sim:\n    command: tdacm run sim\n    x-tdacm: {nices: 5}\n")
    with pytest.raises(ConfigError, match="nices"):
        load_stack(p)
    # the compose specification's container keys and x- extensions stay accepted
    p = _write(tmp_path, "  sim:\n    command: tdacm run sim\n    image: tdacm:local\n"
                         "    network_mode: host\n    x-note: anything\n")
    assert list(load_stack(p).services) == ["sim"]


def test_a_bad_setting_fails_the_check_under_the_stacks_environment(tmp_path: Path) -> None:
    """The service's own settings model, its --set and the TDACM_SET the file gives it; a
    profile-only service is checked too; nothing starts (no router on this port)."""
    p = _write(tmp_path,
               "  sim:\n    command: tdacm run sim --set rates.force=-5\n"
               "  safety:\n    command: tdacm run safety\n"
               "    environment: {TDACM_SET: 'no_such_key=1'}\n"
               "  viewer:\n    command: tdacm run viewer\n    profiles: [viewer]\n"
               "  tool:\n    command: definitely-not-a-program-tdacm --x\n")
    res = {r.name: r for r in check_stack(p)}
    assert set(res) == {"sim", "safety", "viewer", "tool"}
    assert not res["sim"].ok and "rates.force" in res["sim"].detail
    assert not res["safety"].ok and "unknown key 'no_such_key'" in res["safety"].detail
    assert res["viewer"].ok and res["viewer"].checked
    assert not res["tool"].ok and "not on PATH" in res["tool"].detail


def test_print_settings_shows_value_default_and_description(
        capsys: pytest.CaptureFixture[str]) -> None:
    s = SafetySettings.model_validate({"robot": "acm2"})
    info = {i.key: i for i in describe_settings(s)}
    assert info["robot"].value == "acm2" and info["robot"].default == "acm1"
    assert info["robot"].description == "key prefix tdacm/<robot>"
    assert info["zenoh.connect"].default == ["tcp/127.0.0.1:7447"]  # sections flattened
    text = settings_table(s)
    assert 'robot = "acm2"    (default "acm1")' in text
    assert 'zenoh.mode = "client"\n' in text  # at its default: no default shown
    assert cli_run.main(["safety", "--print-settings", "json", "--set", "robot=acm3"]) == 0
    assert json.loads(capsys.readouterr().out)["robot"] == "acm3"
    assert cli_run.main(["safety", "--print-settings"]) == 0
    assert "zenoh.recovery_cache = 2048\n    samples each publisher keeps" in \
        capsys.readouterr().out


def test_run_help_lists_the_services_and_version_exists(
        capsys: pytest.CaptureFixture[str]) -> None:
    assert cli_run.main(["--help"]) == 0
    out = capsys.readouterr().out
    for name in ("router", "sim", "controller", "safety", "force.emulator", "tendons.emulator"):
        assert name in cli_run.available() and name in out
    assert "experiments" not in cli_run.available() and "cli" not in cli_run.available()
    assert cli_run.main(["nosuch"]) == 2
    assert "available: router" in capsys.readouterr().err
    assert cli_main.main(["--version"]) == 0
    assert capsys.readouterr().out.startswith("tdacm 0.")


def test_every_shared_setting_has_a_description() -> None:
    """What every service inherits (the bus, the guards, the health period, the log level) is
    described once, so each service's --print-settings explains it."""
    from services.runtime.settings import ServiceSettings, TlsSettings

    tls = TlsSettings(root_ca=Path("ca.pem"), cert=Path("a.pem"), key=Path("a.key"))
    s = ServiceSettings.model_validate({"zenoh": {"tls": tls.model_dump()}})
    bare = [i.key for i in describe_settings(s) if not i.description]
    assert not bare, bare
