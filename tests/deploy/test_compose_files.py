"""Every stack in deploy/ (and docker-compose.yml) is a valid compose file that `tdacm up` can run:
services resolve, dependencies exist, endpoints stay on loopback, multicast stays off."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from services.cli.compose import load_stack
from services.cli.run import resolve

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
