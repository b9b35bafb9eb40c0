"""``tdacm view FILE.mcap``: a recorded run -> ``.rrd`` through `RerunBridge` (or Rerun's own
``rerun mcap convert``, which maps Foxglove types and reflects our protobuf, with `native`)."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import rerun as rr
from tqdm import tqdm

from services.runtime.logfile import LogFile
from services.viewer.blueprint import blueprint
from services.viewer.bridge import BridgeStats, RerunBridge

APP_ID = "tdacm"


def rerun_cli() -> Path:
    """The ``rerun`` binary of the installed rerun-sdk wheel (``RERUN_CLI_PATH`` overrides).

    The binary itself, not the ``rerun`` console script next to the interpreter: that script
    runs the binary as *its* child, so stopping or parent-death-signalling the script would
    leave the binary (a ``--serve-grpc`` proxy on its port) behind."""
    override = os.environ.get("RERUN_CLI_PATH")
    if override:
        return Path(override)
    import rerun_cli as pkg

    exe = Path(pkg.__file__).with_name("rerun")
    if not exe.exists():
        raise FileNotFoundError(f"no rerun binary in {exe.parent} (rerun-sdk's rerun_cli)")
    return exe


def convert_native(mcap: Path, out: Path) -> None:
    """``rerun mcap convert`` (the Rerun CLI; analytics off)."""
    r = subprocess.run([str(rerun_cli()), "mcap", "convert", str(mcap), "-o", str(out)],
                       capture_output=True, text=True,
                       env={**os.environ, "RERUN_ANALYTICS": "0"}, check=False)
    if r.returncode != 0:
        raise RuntimeError(f"rerun mcap convert {mcap} failed:\n{r.stderr[-2000:]}")


def convert(mcap: Path, out: Path, image_hz: float = 10.0, pose_hz: float = 30.0,
            progress: bool = False) -> BridgeStats:
    """Write `out` (.rrd) from `mcap`, decoding with the file's embedded schemas only; the
    recording's default blueprint is `services.viewer.blueprint`'s."""
    lf = LogFile(mcap)
    rec = rr.RecordingStream(APP_ID, recording_id=mcap.stem)
    rec.save(out, default_blueprint=blueprint())
    bridge = RerunBridge(rec, image_hz=image_hz, pose_hz=pose_hz)
    it = lf.ordered()
    for m in tqdm(it, disable=not progress, unit="msg", desc=mcap.name):
        if bridge.wants(m.topic):
            bridge.handle(m.topic, lf.decode(m))
    bridge.flush()
    rec.flush()
    rec.disconnect()
    return bridge.stats
