"""A PNG of the shipped Rerun blueprint (services/viewer/blueprint.py) on a recorded run.

    python tools/rerun_screenshot.py runs/sim_<utc>.mcap docs/images/rerun_blueprint.png

Converts the MCAP with ``tdacm view`` (which writes the blueprint into the .rrd), adds a time
panel that plays to the end at once (the viewer opens at the start, before the first image),
and runs the viewer's own ``--screenshot-to``. It needs a display: on a headless machine run it
under Xvfb with Mesa's software Vulkan (``apt-get install xvfb mesa-vulkan-drivers``;
``Xvfb :99 & DISPLAY=:99 WGPU_BACKEND=vulkan python tools/rerun_screenshot.py ...``). With a
software rasteriser the viewer may take the picture before the camera image is decoded: the
panel then shows its loading dots over the lines.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import rerun.blueprint as rrb

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from services.viewer import blueprint as bp  # noqa: E402
from services.viewer.convert import APP_ID  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("mcap", type=Path)
    p.add_argument("out", type=Path)
    p.add_argument("--size", default="1600x1000", help="window size in logical points")
    a = p.parse_args(argv)
    rerun = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    with tempfile.TemporaryDirectory() as tmp:
        rrd, rbl = Path(tmp) / "run.rrd", Path(tmp) / "shot.rbl"
        subprocess.run([sys.executable, "-m", "services.cli.main", "view", str(a.mcap), "-o", str(rrd)],
                       check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
        # the shipped blueprint plus a time panel that plays to the end of the run at once
        bp.blueprint(rrb.TimePanel(timeline="stamp", playback_speed=2000.0)).save(APP_ID, str(rbl))
        subprocess.run([rerun, "--port", "0", "--window-size", a.size, "--screenshot-to", str(a.out),
                        str(rrd), str(rbl)], check=True, timeout=300)
    print(a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
