"""Screenshot of an HTML report in headless Debian chromium (docs/report_screenshot.png; run by hand).

    .venv/bin/python benchmarks/report_screenshot.py REPORT.html docs/report_screenshot.png [--height 1500]

The README shows the committed screenshot; it was made from the F-16 report of docs/guide.md.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("report", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--width", type=int, default=1200)
    parser.add_argument("--height", type=int, default=1500)
    parser.add_argument("--scroll-to", default=None, help="id of an element to scroll to first")
    args = parser.parse_args()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": args.width, "height": args.height})
        page.goto(args.report.resolve().as_uri())
        page.wait_for_load_state("load")
        if args.scroll_to:
            page.locator(f"#{args.scroll_to}").scroll_into_view_if_needed()
        page.screenshot(path=str(args.out))
        browser.close()
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
