"""The workbench in a real browser: headless Chromium (Debian's /usr/bin/chromium, driven by
Playwright) opens the page, waits for the 3D scene, clicks Record, waits, clicks Save, and the episode
is found on disk. A screenshot is kept in test-artifacts/ (git-ignored). CI installs Chromium
(.ci/run), so this test runs there; it fails, never skips, when the browser is missing."""

from __future__ import annotations

from pathlib import Path

from playwright.sync_api import sync_playwright
from workbench_helpers import start_workbench, wait_for

from grmg.episodes import read_episode

CHROMIUM = Path("/usr/bin/chromium")
ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
ARTIFACTS = Path(__file__).resolve().parents[1] / "test-artifacts"


def test_record_and_save_from_headless_chromium(tmp_path):
    assert CHROMIUM.is_file(), f"{CHROMIUM} is missing: apt-get install chromium (.ci/run does)"
    bench = start_workbench(tmp_path / "recordings")
    try:
        with sync_playwright() as p:
            context = p.chromium.launch_persistent_context(
                str(tmp_path / "profile"),  # a fresh profile every run
                executable_path=str(CHROMIUM),
                args=ARGS,
                headless=True,
                viewport={"width": 1400, "height": 900},
            )
            page = context.new_page()
            page.goto(bench.url)
            wait_for(lambda: bench.arbiter.holder is not None, "the page to connect and get control", 60)
            page.locator("canvas").first.wait_for(state="visible", timeout=60_000)
            record = page.get_by_role("button", name="Record", exact=True)
            record.wait_for(state="visible", timeout=60_000)
            wait_for(lambda: len(bench.mirror.push_times) > 0, "the scene to be pushed")
            page.wait_for_timeout(1500)  # let WebGL draw the meshes it was sent
            record.click()
            wait_for(lambda: bench.session.recorder.frames >= 20, "two seconds of recording", 60)
            page.get_by_role("button", name="Save", exact=True).click()
            wait_for(lambda: list(bench.config.recordings.glob("*.mcap")), "the saved episode", 60)
            wait_for(lambda: "Saved" in page.inner_text("body"), "the page's status line", 60)
            ARTIFACTS.mkdir(exist_ok=True)
            page.screenshot(path=str(ARTIFACTS / "workbench.png"))
            context.close()
    finally:
        bench.stop()
    (path,) = bench.config.recordings.glob("*.mcap")
    episode = read_episode(path)
    assert len(episode) >= 20 and episode.meta.annotation == "no_text" and episode.meta.source == "teleop"
    assert (ARTIFACTS / "workbench.png").stat().st_size > 10_000
