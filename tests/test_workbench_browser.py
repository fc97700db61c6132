"""The workbench in a real browser: headless Chromium (Debian's /usr/bin/chromium, driven by
Playwright) opens the page, waits for the 3D scene, clicks Record, waits, clicks Save, and the episode
is found on disk. A screenshot is kept in test-artifacts/ (git-ignored). CI installs Chromium
(.ci/run), so this test runs there; it fails, never skips, when the browser is missing."""

from __future__ import annotations

from pathlib import Path

from headless import close_page, open_page
from playwright.sync_api import sync_playwright
from workbench_helpers import start_workbench, wait_for

from grmg.episodes import read_episode

ARTIFACTS = Path(__file__).resolve().parents[1] / "test-artifacts"


def test_record_and_save_from_headless_chromium(tmp_path):
    bench = start_workbench(tmp_path / "recordings")
    try:
        with sync_playwright() as p:
            context, page = open_page(p, bench.url, tmp_path / "profile")
            wait_for(lambda: bench.arbiter.holder is not None, "the page to connect and get control", 60)
            wait_for(lambda: len(bench.mirror.push_times) > 0, "the scene to be pushed")
            page.wait_for_timeout(1000)  # let WebGL draw the meshes it was sent
            page.get_by_role("button", name="Record", exact=True).click()
            wait_for(lambda: bench.session.recorder.frames >= 20, "two seconds of recording", 60)
            page.get_by_role("button", name="Save", exact=True).click()
            wait_for(lambda: list(bench.config.recordings.glob("*.mcap")), "the saved episode", 60)
            wait_for(lambda: "Saved" in page.inner_text("body"), "the page's status line", 60)
            ARTIFACTS.mkdir(exist_ok=True)
            page.screenshot(path=str(ARTIFACTS / "workbench.png"))
            close_page(context, page)
    finally:
        bench.stop()
    (path,) = bench.config.recordings.glob("*.mcap")
    episode = read_episode(path)
    assert len(episode) >= 20 and episode.meta.annotation == "no_text" and episode.meta.source == "teleop"
    assert (ARTIFACTS / "workbench.png").stat().st_size > 10_000
