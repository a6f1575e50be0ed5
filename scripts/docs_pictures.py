"""Regenerate the pictures under docs/pictures/ from the shipped nets and scenarios.

    .venv/bin/python scripts/docs_pictures.py

- docs/pictures/diagrams/: `rulelang diagram generated_nets --png` (every net + hierarchy);
- docs/pictures/timeline-stop-intersection.{png,svg}: the stop scenario, simulated, drawn;
- docs/pictures/monitor.png: the monitor playing that run back, stopped while the stop
  behaviour waits for a safe merge (headless Debian Chromium, as the browser test uses).
"""

from __future__ import annotations

import json
import sys
import tempfile
import threading
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
OUT = REPO / "docs" / "pictures"
FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def main() -> int:
    sys.path.insert(0, str(REPO))
    from dispatcher.deploy.loader import load_bundle
    from dispatcher.sim.scenario import Simulation, load_scenario
    from rulelang import cli
    from rulelang.tools import monitor, timeline
    from rulelang.tools.diagram import load_nets

    nets_dir = REPO / "generated_nets"
    if cli.main(["diagram", str(nets_dir), "-o", str(OUT / "diagrams"), "--png"]) != 0:
        return 1
    result = Simulation(load_bundle(nets_dir),
                        load_scenario(REPO / "scenarios" / "stop_intersection.yaml")).run()
    with tempfile.TemporaryDirectory() as tmp:
        trace = Path(tmp) / "stop_intersection.jsonl"
        trace.write_text("".join(json.dumps(r) + "\n" for r in result.records))
        for suffix in ("png", "svg"):
            out = OUT / f"timeline-stop-intersection.{suffix}"
            if cli.main(["timeline", str(trace), "-o", str(out), "--nets", str(nets_dir)]):
                return 1
        nets = load_nets([nets_dir]).nets
        views = monitor.net_views(nets)
        playback = monitor.Playback(timeline.read_run(trace, nets), views)
        server = monitor.make_server(monitor.Source(playback=playback), views, port=0,
                                     title=playback.run.name)
        threading.Thread(target=server.serve_forever, daemon=True).start()
        try:
            _screenshot(f"http://127.0.0.1:{server.server_port}/", playback.step_at(27.0))
        finally:
            server.shutdown()
            server.server_close()
    print(f"pictures written to {OUT}")
    return 0


def _screenshot(url: str, step: int) -> None:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", headless=True,
                                    args=FLAGS)
        page = browser.new_page(viewport={"width": 1400, "height": 860})
        page.goto(url)
        page.wait_for_selector("body[data-step='0']")
        page.fill("#jumpt", "27")
        page.click("#jump button")
        page.wait_for_selector(f"body[data-step='{step}']")
        page.click("#tab-stop")
        page.screenshot(path=str(OUT / "monitor.png"))
        browser.close()


if __name__ == "__main__":
    sys.exit(main())
