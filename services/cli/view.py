"""`tdacm view FILE.mcap [-o OUT.rrd] [--native] [--open]`: a recorded run in Rerun.
`tdacm view --blueprint [OUT.rbl]`: the viewer's layout (services/viewer/blueprint.py): its views
as JSON, and with OUT.rbl the blueprint file to open beside any recording.

Converts through the project's bridge (3D arm/UAV/wall/target, image with detected and desired
lines, time series) to ``OUT.rrd`` (default: next to the log), or with ``--native`` through
Rerun's own ``rerun mcap convert``. ``--open`` then starts the Rerun viewer on it (needs a
display). Live viewing is the viewer service: ``tdacm run viewer --set mode=serve``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from dataclasses import asdict
from pathlib import Path

import services.viewer  # noqa: F401  (analytics off before rerun loads)
from services.viewer.blueprint import describe
from services.viewer.blueprint import save as save_blueprint
from services.viewer.convert import APP_ID, convert, convert_native, rerun_cli


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="tdacm view", description=__doc__.splitlines()[0])
    p.add_argument("file", type=Path, nargs="?", help="an MCAP log (or an .rrd to open)")
    p.add_argument("-o", "--out", type=Path, help="output .rrd (default FILE.rrd)")
    p.add_argument("--native", action="store_true", help="use `rerun mcap convert`")
    p.add_argument("--image-hz", type=float, default=10.0)
    p.add_argument("--pose-hz", type=float, default=30.0)
    p.add_argument("--open", action="store_true", help="open the result in the Rerun viewer")
    p.add_argument("--blueprint", action="store_true",
                   help="print the layout's views; with FILE (.rbl) write the blueprint there")
    a = p.parse_args(argv)
    if a.blueprint:
        if a.file is not None:
            save_blueprint(a.file, APP_ID)
        print(json.dumps({"views": describe(), "rbl": str(a.file) if a.file else None}, indent=1))
        return 0
    if a.file is None or not a.file.is_file():
        print(f"tdacm view: no such file: {a.file}", file=sys.stderr)
        return 2
    out = a.file
    if a.file.suffix != ".rrd":
        out = a.out or a.file.with_suffix(".rrd")
        if a.native:
            convert_native(a.file, out)
            print(json.dumps({"rrd": str(out), "converter": "rerun mcap convert"}))
        else:
            stats = convert(a.file, out, image_hz=a.image_hz, pose_hz=a.pose_hz,
                            progress=sys.stderr.isatty())
            print(json.dumps({"rrd": str(out), "converter": "tdacm", **asdict(stats)}))
    if a.open:
        return subprocess.call([str(rerun_cli()), str(out)])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
