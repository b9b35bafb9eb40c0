"""``tdacm up --env-file``: docker-compose's KEY=VALUE file for the compose file's ``${VAR}``
expansion, under the environment; deploy/hil.yaml runs the devices' own rates by default and
deploy/hil-2core.env is its 2-core rate profile."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from services.cli.compose import load_stack, read_env_file, substitution_env
from tdacm.errors import ConfigError
from tests.support.procs import REPO, tdacm_argv

HIL = REPO / "deploy" / "hil.yaml"
TWO_CORE = REPO / "deploy" / "hil-2core.env"


def _argv(stack_env: dict[str, str], service: str) -> str:
    return " ".join(load_stack(HIL, env=stack_env).services[service].argv)


def test_the_file_format(tmp_path: Path) -> None:
    f = tmp_path / "x.env"
    f.write_text("# a comment\n\nA=1\nexport B=two words \nC='#not a comment'\n"
                 'D="quoted"\nE=3   # trailing\nF=\n')
    assert read_env_file(f) == {"A": "1", "B": "two words", "C": "#not a comment",
                                "D": "quoted", "E": "3", "F": ""}
    f.write_text("A=1\nnot a line\n")
    with pytest.raises(ConfigError, match=r"x.env:2: expected KEY=VALUE"):
        read_env_file(f)
    with pytest.raises(ConfigError, match="cannot read env file"):
        read_env_file(tmp_path / "missing.env")


def test_the_environment_wins_over_the_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    a, b = tmp_path / "a.env", tmp_path / "b.env"
    a.write_text("TDACM_T_X=a\nTDACM_T_Y=a\n")
    b.write_text("TDACM_T_Y=b\nTDACM_T_Z=b\n")
    monkeypatch.setenv("TDACM_T_Z", "shell")
    env = substitution_env([a, b])
    assert (env["TDACM_T_X"], env["TDACM_T_Y"], env["TDACM_T_Z"]) == ("a", "b", "shell")


def test_hil_runs_the_device_rates_unless_the_2core_profile_is_given() -> None:
    full = {k: v for k, v in substitution_env().items() if not k.startswith("TDACM_")}
    slow = {**full, **read_env_file(TWO_CORE)}
    for env, ft, fps, vicon, cmd in ((full, 1000, 30, 100, 0), (slow, 250, 15, 20, 100)):
        assert f"rates.force={ft} " in _argv(env, "sim") + " "
        assert f"rate_hz={ft} " in _argv(env, "ft_emulator") + " "
        assert f"fps={fps}" in _argv(env, "camera_emulator")
        assert f"rate_hz={vicon}" in _argv(env, "vicon_emulator")
        assert f"command_rate_hz={cmd} " in _argv(env, "controller") + " "
    # every line of the profile is a variable hil.yaml reads
    assert all(f"${{{k}:-" in HIL.read_text() for k in read_env_file(TWO_CORE))


def test_up_check_takes_the_env_file_and_refuses_a_bad_one(tmp_path: Path) -> None:
    ok = subprocess.run(tdacm_argv("up", str(HIL), "--check", "--env-file", str(TWO_CORE)),
                        capture_output=True, text=True, timeout=300, cwd=REPO)
    assert ok.returncode == 0 and "all valid" in ok.stdout, ok.stdout + ok.stderr
    bad = tmp_path / "bad.env"
    bad.write_text("TDACM_FT_RATE 250\n")
    res = subprocess.run(tdacm_argv("up", str(HIL), "--env-file", str(bad), "--for", "1"),
                         capture_output=True, text=True, timeout=120, cwd=REPO)
    assert res.returncode == 2 and "bad.env:1: expected KEY=VALUE" in res.stderr, res.stderr
