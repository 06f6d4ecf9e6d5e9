#!/usr/bin/env python3
"""Take a PNG screenshot of a rovertrac recording as a person sees it, headless.

    python tools/screenshot.py runs/thesis-ch5-case1-compare/recording.rrd docs/img/recording.png

Default (``--web``): serves the recording with Rerun's web viewer on loopback
(``rerun FILE --web-viewer --bind 127.0.0.1``), opens it in headless Chromium driven over the
DevTools protocol (``websockets``), waits ``--wait`` seconds for the viewer to load and paint
(the default 30 s suits a small recording; the 14 MB case-1 comparison needed about 240 s
on an otherwise idle 2-core machine with software WebGL), and saves the page. Needs ``chromium``
(Debian: ``apt-get install chromium``). The viewer shows the recording's default blueprint
(the first tab of the time-series panel).

``--native``: the viewer's own headless screenshot (``rr.experimental.ViewerClient``), which
needs a Vulkan driver (Debian's ``mesa-vulkan-drivers`` on a machine without a GPU): much
faster than the web viewer here (a 3 s run's recording in about 50 s with ``--wait 35`` on the
loaded 2-core machine, where the web viewer still showed its welcome page after 120 s).
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_http(url: str, timeout: float) -> None:
    end = time.time() + timeout
    while time.time() < end:
        try:
            with urllib.request.urlopen(url, timeout=2):
                return
        except OSError:
            time.sleep(0.5)
    raise TimeoutError(f"{url} did not answer in {timeout:g} s")


async def _devtools_shot(ws_url: str, page_url: str, out: str, wait: float, width: int, height: int) -> None:
    import websockets

    async with websockets.connect(ws_url, max_size=1 << 28) as ws:
        n = 0

        async def call(method: str, **params):
            nonlocal n
            n += 1
            my = n
            await ws.send(json.dumps({"id": my, "method": method, "params": params}))
            while True:
                msg = json.loads(await ws.recv())
                if msg.get("id") == my:
                    return msg.get("result", {})

        await call("Emulation.setDeviceMetricsOverride", width=width, height=height, deviceScaleFactor=1, mobile=False)
        await call("Page.enable")
        await call("Page.navigate", url=page_url)
        await asyncio.sleep(wait)
        shot = await call("Page.captureScreenshot", format="png")
        with open(out, "wb") as fh:
            fh.write(base64.b64decode(shot["data"]))


def web_screenshot(rrd: str, png: str, wait: float = 30.0, width: int = 1600, height: int = 900) -> None:
    """Serve ``rrd`` with Rerun's web viewer on loopback and screenshot it with headless Chromium."""
    chromium = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("chrome-headless-shell")
    if chromium is None:
        raise FileNotFoundError("no chromium on PATH (Debian: apt-get install chromium)")
    web, grpc, dbg = _free_port(), _free_port(), _free_port()
    viewer = subprocess.Popen([sys.executable, "-m", "rerun", os.path.abspath(rrd), "--web-viewer", "--bind", "127.0.0.1",
                               "--web-viewer-port", str(web), "--port", str(grpc)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    profile = tempfile.mkdtemp(prefix="rovertrac-chromium-")
    browser = None
    try:
        _wait_http(f"http://127.0.0.1:{web}/", 60)
        browser = subprocess.Popen([chromium, "--headless=new", "--no-sandbox", "--disable-gpu-sandbox",
                                    "--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--ignore-gpu-blocklist",
                                    f"--remote-debugging-port={dbg}", "--remote-debugging-address=127.0.0.1",
                                    f"--user-data-dir={profile}", f"--window-size={width},{height}", "about:blank"],
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        _wait_http(f"http://127.0.0.1:{dbg}/json/version", 60)
        with urllib.request.urlopen(f"http://127.0.0.1:{dbg}/json/list") as r:
            pages = [p for p in json.load(r) if p.get("type") == "page"]
        page = (f"http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy")
        asyncio.run(_devtools_shot(pages[0]["webSocketDebuggerUrl"], page, png, wait, width, height))
    finally:
        # each in a session of its own, ended as a whole: `python -m rerun` runs the viewer binary as
        # a child, which outlived a terminate() of the wrapper (and kept a core busy)
        for p in (browser, viewer):
            if p is not None:
                _end_group(p)
        shutil.rmtree(profile, ignore_errors=True)


def _end_group(p: subprocess.Popen) -> None:
    """End the process group of ``p`` (started with ``start_new_session``): SIGTERM, then SIGKILL
    to whatever of it is left after 10 s."""
    import signal

    for sig, grace in ((signal.SIGTERM, 10.0), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(p.pid, sig)
        except ProcessLookupError:
            return
        end = time.time() + grace
        while time.time() < end:
            p.poll()  # reap the leader, so that only live members keep the group
            try:
                os.killpg(p.pid, 0)
            except ProcessLookupError:
                return
            time.sleep(0.2)


def native_screenshot(rrd: str, png: str, wait: float, port: int, attempts: int = 3) -> None:
    """The headless viewer's own screenshot; a viewer that does not answer in time (its control
    call raises ``TimeoutError``, seen on a loaded machine while it starts) is quit and spawned
    again, up to ``attempts`` times."""
    import rerun as rr

    for k in range(attempts):
        viewer = rr.experimental.ViewerClient.spawn(headless=True, port=port, hide_welcome_screen=True)
        try:
            viewer.open(os.path.abspath(rrd))
            time.sleep(wait)
            viewer.save_screenshot(os.path.abspath(png))
            return
        except TimeoutError:
            if k == attempts - 1:
                raise
            print(f"screenshot: the viewer did not answer in time, attempt {k + 2} of {attempts}", file=sys.stderr)
        finally:
            viewer.quit()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("rrd", help="recording.rrd to show")
    ap.add_argument("png", help="where to write the screenshot")
    ap.add_argument("--wait", type=float, default=30.0, help="seconds to let the viewer load and paint [s]")
    ap.add_argument("--size", default="1600x900", help="page size in pixels, WIDTHxHEIGHT")
    ap.add_argument("--native", action="store_true", help="the viewer's own headless screenshot (needs Vulkan)")
    ap.add_argument("--port", type=int, default=9888, help="loopback gRPC port of the spawned native viewer")
    args = ap.parse_args(argv)
    if not os.path.isfile(args.rrd):
        print(f"screenshot: no such recording: {args.rrd}", file=sys.stderr)
        return 2
    if args.native:
        native_screenshot(args.rrd, args.png, args.wait, args.port)
    else:
        w, h = (int(x) for x in args.size.lower().split("x"))
        web_screenshot(args.rrd, args.png, args.wait, w, h)
    print(args.png)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
