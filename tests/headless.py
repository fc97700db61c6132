"""Opening the workbench in headless Chromium, for the real-browser test and the benchmark.

Playwright drives Debian's ``/usr/bin/chromium`` (Playwright's own browser download is not used;
CI installs the Debian package), with a fresh profile each time and everything that would reach the
network switched off. Playwright is a test dependency, so the caller passes its running instance.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
)
TIMEOUT_MS = 60_000  # software WebGL on two cores: loading the page and the scene takes seconds


def open_page(playwright: Any, url: str, profile: Path) -> tuple[Any, Any]:
    """A Chromium context with a fresh profile in ``profile`` and a page showing the workbench at
    ``url`` once its panel is up; returns (context, page); hand both to ``close_page`` when done."""
    if not CHROMIUM.is_file():
        raise FileNotFoundError(f"{CHROMIUM} is missing: install Debian's chromium (.ci/run does)")
    context = playwright.chromium.launch_persistent_context(
        str(profile),
        executable_path=str(CHROMIUM),
        args=list(CHROMIUM_ARGS),
        headless=True,
        viewport={"width": 1400, "height": 900},
    )
    page = context.new_page()
    page.goto(url)
    page.locator("canvas").first.wait_for(state="visible", timeout=TIMEOUT_MS)
    page.get_by_role("button", name="Record", exact=True).wait_for(state="visible", timeout=TIMEOUT_MS)
    return context, page


def close_page(context: Any, page: Any) -> None:
    """Leave the workbench for a blank page, then close the context.

    Closing a context whose page still renders the scene in software WebGL and streams viser's
    websocket once hung in ``BrowserContext.close`` on a loaded two-core machine; a blank page has
    nothing left to render or receive, so the close has no busy renderer to wait on."""
    page.goto("about:blank", timeout=TIMEOUT_MS)
    context.close()
