#!/usr/bin/env python3
"""Take a PNG screenshot of a rovertrac recording with the Rerun viewer, headless.

    python tools/screenshot.py runs/thesis-ch5-case1/recording.rrd docs/img/recording.png

Needs a Vulkan driver the viewer can render with; on a machine with no GPU, Debian's
``mesa-vulkan-drivers`` (llvmpipe) is enough. The viewer is spawned on loopback, opens the
recording, waits ``--wait`` seconds for it to load and paint, saves the screenshot and quits.
"""

from __future__ import annotations

import argparse
import os
import sys
import time


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("rrd", help="recording.rrd to show")
    ap.add_argument("png", help="where to write the screenshot")
    ap.add_argument("--wait", type=float, default=15.0, help="seconds to let the viewer load and paint [s]")
    ap.add_argument("--port", type=int, default=9888, help="loopback gRPC port of the spawned viewer")
    args = ap.parse_args(argv)
    if not os.path.isfile(args.rrd):
        print(f"screenshot: no such recording: {args.rrd}", file=sys.stderr)
        return 2
    import rerun as rr

    viewer = rr.experimental.ViewerClient.spawn(headless=True, port=args.port, hide_welcome_screen=True)
    try:
        viewer.open(os.path.abspath(args.rrd))
        time.sleep(args.wait)
        viewer.save_screenshot(os.path.abspath(args.png))
    finally:
        viewer.quit()
    print(args.png)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
