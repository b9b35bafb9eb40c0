"""Self-describing logs (issue 20, item 6): each service's effective settings in the MCAP.

Real processes on a real router: a controller started *before* the recorder (its record comes
through the token history), the recorder, and a replay started *after* it (a late joiner).
The recording then holds one ``tdacm.settings.<instance>`` record per service on the bus, each
the settings that process ran with, and ``tdacm resim RUN.mcap`` needs no ``--config``: it
gives the outputs, bit for bit, that ``--config`` gives, and not those of the defaults.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from pydantic import Field, SecretStr

from schemas import runtime_pb2
from services.recorder.writer import McapFileSink
from services.runtime.logfile import LogFile
from services.runtime.provenance import (
    META_SETTINGS_PREFIX,
    REDACTED,
    git_revision,
    metadata_of,
    recorded_services,
    settings_from_metadata,
    settings_record,
)
from services.runtime.settings import ServiceSettings, TlsSettings, load_settings
from tests.record.test_record_controller import INPUTS, OUTPUTS, _input_log
from tests.support.bus import Bus

ROOT = Path(__file__).resolve().parents[2]
CONTROLLER_CONFIG = {"auto_start": True, "jacobian": "camera", "vision_hold_s": 0.25}


class _WithSecrets(ServiceSettings):
    db_password: str = Field("hunter2")
    api_token: SecretStr = Field(SecretStr("abc"))
    signing_key_file: str = Field("/etc/tdacm/mavlink.key")
    rate_hz: float = 7.5


def test_a_record_holds_the_settings_without_their_secrets(tmp_path: Path) -> None:
    tls = TlsSettings(root_ca=Path("/c/ca.pem"), cert=Path("/c/x.pem"), key=Path("/c/x.key"))
    s = load_settings(_WithSecrets, overrides=["rate_hz=9"])
    s = s.model_copy(update={"zenoh": s.zenoh.model_copy(update={"tls": tls})})
    rec = settings_record("demo", "demo2", s)
    text = json.dumps(rec)
    assert "hunter2" not in text and "abc" not in text
    got = rec["settings"]
    assert got["db_password"] == REDACTED and got["api_token"] == REDACTED
    # paths to key files say which key, not the key: kept (the name has no secret word)
    assert got["zenoh"]["tls"]["key"] == "/c/x.key"
    assert got["signing_key_file"] == "/etc/tdacm/mavlink.key"
    assert got["rate_hz"] == 9.0 and rec["instance"] == "demo2" and rec["service"] == "demo"
    assert rec["tdacm_version"] and rec["git_revision"]
    # outside a repository of its own: unknown (or the commit an install recorded), no error
    assert git_revision(tmp_path) != "" and "-dirty" not in git_revision(tmp_path)


def _resim(path: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "services.cli.main", "resim", str(path), "--json", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=180,
    )


def _print_settings(name: str, *args: str) -> dict:
    r = subprocess.run(
        [sys.executable, "-m", "services.cli.main", "run", name, "--print-settings", "json", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
        env={"PATH": "/usr/bin:/bin"},
    )
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_the_log_records_each_service_and_resim_needs_no_config(
    tmp_path: Path, run_service, bus: Bus, zenoh_router: str
) -> None:
    inputs, log = tmp_path / "inputs.mcap", tmp_path / "run.mcap"
    _input_log(inputs)
    cfg = tmp_path / "controller.yaml"
    cfg.write_text(json.dumps(CONTROLLER_CONFIG))  # JSON is YAML
    ctl = run_service("controller", config=str(cfg))
    bus.wait_for("health/controller", runtime_pb2.Health, timeout=60)
    rec = run_service("recorder", f"out={log}", f"topics={INPUTS + OUTPUTS}")
    bus.wait_for("health/recorder", runtime_pb2.Health, timeout=30)
    rp = run_service("recorder.replay", f"file={inputs}", f"include={INPUTS}", "force=true")
    assert rp.wait(60) == 0, rp.output()
    assert ctl.stop() == 0, ctl.output()
    assert rec.stop() == 0, rec.output()

    md = LogFile(log).read_metadata()
    recs = recorded_services(md)
    # one per service on the bus: the router, the controller that was up before the
    # recorder, the recorder itself, and the replay that came after it
    assert set(recs) == {"router", "controller", "recorder", "replay"}, sorted(md)
    assert sum(n.startswith(META_SETTINGS_PREFIX) for n in md) == 4
    assert {r["service"] for r in recs.values()} == set(recs)
    for r in recs.values():
        assert r["tdacm_version"] and r["git_revision"] and int(r["pid"]) > 0
    assert md["tdacm.recording"]["tdacm_version"] == recs["recorder"]["tdacm_version"]
    # each record is what that process ran with: the controller's equals what
    # `tdacm run controller --config cfg --set <the router>` resolves (identity filled in)
    ctl_rec = settings_from_metadata(recs["controller"])
    expect = _print_settings(
        "controller",
        "--config",
        str(cfg),
        "--set",
        f"zenoh.connect=['{zenoh_router}']",
        "--set",
        "health_period_s=0.5",
    )
    expect["zenoh"]["identity"] = "controller"
    assert {k: v for k, v in ctl_rec.items() if k != "zenoh"} == {
        k: v for k, v in expect.items() if k != "zenoh"
    }
    assert ctl_rec["zenoh"]["connect"] == [zenoh_router]
    assert ctl_rec["vision_hold_s"] == 0.25 and ctl_rec["jacobian"] == "camera"
    assert settings_from_metadata(recs["replay"])["file"] == str(inputs)

    # resim from the recorded settings = resim with the run's --config, bit for bit
    plain = _resim(log)
    assert plain.returncode in (0, 1), plain.stderr
    assert "no settings record" not in plain.stderr
    a = json.loads(plain.stdout)
    b = json.loads(_resim(log, "--config", str(cfg)).stdout)
    assert a["settings"].startswith("recorded (tdacm.settings.controller)")
    assert a["digest"] == b["digest"] and a["inputs_fed"] == b["inputs_fed"]
    for topic in OUTPUTS:
        assert a["topics"][topic]["matched"] > 0, topic
        assert a["topics"][topic] == b["topics"][topic], topic
    # and the settings matter: the defaults give other outputs
    dflt = _resim(log, "--ignore-recorded-settings")
    assert dflt.returncode in (0, 1), dflt.stderr
    assert json.loads(dflt.stdout)["digest"] != a["digest"]


def test_resim_of_an_old_log_falls_back_with_a_note(tmp_path: Path) -> None:
    """A log without settings records (before 2026-12-22) still resims, from the defaults
    and what the command line gives, and says so."""
    log = tmp_path / "old.mcap"
    _input_log(log)  # inputs only, no records: as an old recording
    assert not recorded_services(LogFile(log).read_metadata())
    r = _resim(log, "--set", "auto_start=true")
    assert r.returncode in (0, 1), r.stderr
    assert "no settings record" in r.stderr and "--config" in r.stderr
    assert json.loads(r.stdout)["settings"].startswith("defaults + --set")


def _log_with_records(path: Path, services: dict[str, ServiceSettings]) -> Path:
    meta = {META_SETTINGS_PREFIX + n: metadata_of(settings_record(n, n, st)) for n, st in services.items()}
    McapFileSink(path, metadata=meta).close()
    return path


def test_score_takes_the_status_clock_from_the_records(tmp_path: Path) -> None:
    """`tdacm experiment score`: a log that records a device service is the HIL's (wall
    stamps), one with only the sim's is the sim stack's, one without records is taken for
    the sim stack and says that it assumed so."""
    from services.controller.service import ControllerSettings
    from services.experiments.score import run_settings

    ctl = load_settings(ControllerSettings, overrides=["delay_compensation_s=0.02"])
    hil = run_settings(
        _log_with_records(tmp_path / "hil.mcap", {"force": ServiceSettings(), "controller": ctl})
    )
    assert hil["status_clock"] == "wall" and hil["source"] == "recorded"
    assert hil["controller"]["delay_compensation_s"] == 0.02
    sim = run_settings(
        _log_with_records(tmp_path / "sim.mcap", {"sim": ServiceSettings(), "controller": ctl})
    )
    assert sim["status_clock"] == "sim" and sim["services"] == ["controller", "sim"]
    old = run_settings(_log_with_records(tmp_path / "old.mcap", {}))
    assert old["status_clock"] == "sim" and old["source"].startswith("none")
    assert old["controller"] is None
