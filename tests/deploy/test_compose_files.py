"""Every stack in deploy/ (and docker-compose.yml) is a valid compose file that `tdacm up` can run:
services resolve, dependencies exist, endpoints stay on loopback, multicast stays off."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from pathlib import Path
from typing import Any

import pytest

from services.cli.acl import ROUTERS
from services.cli.certs import generate
from services.cli.compose import ServiceSpec, load_stack
from services.cli.run import resolve
from services.runtime.bus import zenoh_config
from services.runtime.settings import ZenohSettings

REPO = Path(__file__).resolve().parents[2]
STACKS = sorted((REPO / "deploy").glob("*.yaml"))
COMPOSE_FILES = [*STACKS, REPO / "docker-compose.yml"]
ENV = {"TDACM_PORT": "7447", "HOME": os.environ.get("HOME", "/root"),
       "PATH": os.environ.get("PATH", "")}


def test_the_default_stacks_exist() -> None:
    names = {p.name for p in STACKS}
    assert {"sim.yaml", "aircraft.yaml", "ground.yaml", "hil.yaml"} <= names


@pytest.mark.parametrize("path", STACKS, ids=lambda p: p.name)
def test_stack_loads_and_every_service_resolves(path: Path) -> None:
    stack = load_stack(path, env=ENV)
    for spec in stack.services.values():
        if spec.argv[0] == "tdacm" and spec.argv[1] == "run":
            resolve(spec.argv[2])  # raises LookupError if the service does not exist


@pytest.mark.parametrize("path", [*COMPOSE_FILES, *sorted((REPO / "deploy").rglob("*.json5"))],
                         ids=lambda p: p.name)
def test_network_hygiene(path: Path) -> None:
    text = path.read_text()
    assert "0.0.0.0" not in text, f"{path.name} binds every interface"
    assert not re.search(r"multicast\S*\s*[:=]\s*true", text, re.I), f"{path.name}: multicast on"
    assert "udp_multicast" not in text
    for endpoint in re.findall(r"(?:tcp|udp|tls)/([^:'\"\s\]]+):", text):
        assert endpoint in ("127.0.0.1", "localhost") or endpoint.startswith("${"), (
            f"{path.name}: endpoint host {endpoint} is not loopback and not a named variable")
    # plaintext leaves the machine only by an explicit opt-out (zenoh.insecure_plaintext):
    # a tcp/ or udp/ endpoint names loopback literally, never a variable that could be an address
    for scheme, host in re.findall(r"\b(tcp|udp)/([^:'\"\s\]]+):", text):
        assert host in ("127.0.0.1", "localhost"), (
            f"{path.name}: plaintext endpoint {scheme}/{host} may leave loopback")
    assert not re.search(r"\$\{[A-Za-z_]*ENDPOINT", text), (
        f"{path.name}: a whole endpoint from a variable could be a plaintext one")


@pytest.mark.parametrize("path", COMPOSE_FILES, ids=lambda p: p.name)
def test_docker_compose_accepts_it(path: Path) -> None:
    exe = shutil.which("docker-compose")
    if exe is None:
        if os.environ.get("TDACM_REQUIRE_COMPOSE"):
            pytest.fail("docker-compose is required here (TDACM_REQUIRE_COMPOSE) but not installed")
        pytest.skip("Debian's docker-compose is not installed "
                    "(apt-get install --no-install-recommends docker-compose)")
    res = subprocess.run([exe, "-f", str(path), "config", "-q"], capture_output=True, text=True,
                         env=ENV, cwd=REPO)
    assert res.returncode == 0, res.stderr


def _effective_zenoh(spec: ServiceSpec, monkeypatch: pytest.MonkeyPatch,
                     capsys: pytest.CaptureFixture[str]) -> tuple[str, dict[str, Any]]:
    """The service's identity and bus settings as it would run them: its own ``main`` with
    ``--print-settings``, under the environment the launcher gives it."""
    assert spec.argv[:2] == ["tdacm", "run"], spec.argv
    monkeypatch.setenv("TDACM_SET", spec.environment.get("TDACM_SET", ""))
    capsys.readouterr()
    assert resolve(spec.argv[2])([*spec.argv[3:], "--print-settings", "json"]) == 0
    settings = json.loads(capsys.readouterr().out)
    return settings["instance"] or spec.argv[2], settings["zenoh"]


@pytest.mark.parametrize("name", ["aircraft.yaml", "ground.yaml"])
def test_the_two_machine_deploy_is_mutual_tls_with_access_control_by_default(
        name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    """Every service joins over tls/ with the certificate ``tdacm certs`` issues for its name,
    the routers enforce the shipped default-deny ACL, and the launcher itself joins so too; even
    with the ground at a real address. TDACM_PLAINTEXT=1 is the one way to plaintext."""
    monkeypatch.chdir(REPO)
    certs = tmp_path / "certs"
    generate(certs, ["127.0.0.1"])
    # the tendons service checks the drives' endpoint table at start-up: the emulator's stands
    # in for the aircraft's firmware file here
    env = {**ENV, "TDACM_CERTS": str(certs), "TDACM_GROUND_ADDR": "192.0.2.7",
           "TDACM_ODRIVE_FLAT_JSON": str(REPO / "services/tendons/emulator_endpoints.json")}
    stack = load_stack(REPO / "deploy" / name, env=env)
    launcher = ZenohSettings.model_validate({**stack.bus, "connect": [stack.connect]})
    assert stack.connect and stack.connect.startswith("tls/")
    assert launcher.identity == "launcher" and not launcher.insecure_plaintext
    assert zenoh_config(launcher.model_copy(update={"mode": "client"})) is not None
    routers = 0
    for spec in stack.services.values():
        identity, z = _effective_zenoh(spec, monkeypatch, capsys)
        assert identity == spec.name, "the launcher waits on a service's token by compose name"
        endpoints = z["connect"] + z["listen"]
        assert endpoints and all(e.startswith("tls/") for e in endpoints), (spec.name, endpoints)
        assert z["insecure_plaintext"] is False
        zs = ZenohSettings.model_validate({**z, "identity": identity})
        tls = zs.resolved_tls()  # the certificate of its name exists
        assert tls is not None and tls.mtls and tls.cert == certs / f"{identity}.pem"
        if z["mode"] == "router":
            routers += 1
            assert identity in ROUTERS.values()
            acl = json.loads(zenoh_config(zs).get_json("access_control"))
            assert acl["enabled"] is True and acl["default_permission"] == "deny"
    assert routers == 1
    plain = load_stack(REPO / "deploy" / name, env={**env, "TDACM_PLAINTEXT": "1"})
    for spec in plain.services.values():
        _, z = _effective_zenoh(spec, monkeypatch, capsys)
        assert z["insecure_plaintext"] is True, spec.name
