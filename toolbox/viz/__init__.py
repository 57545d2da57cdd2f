"""Viewing results in the browser: self-contained meshcat pages and a headless check.

* :func:`static_visualizer` gives a ``meshcat.Visualizer`` that records commands instead
  of sending them to a server; :func:`write_page` turns them into one HTML file with the
  viewer's JavaScript inlined, which opens offline.
* :func:`open_page` loads a page in headless Chromium over the DevTools protocol and
  reports its screenshot, console errors, network requests and load time (for tests and
  benchmarks of such pages).
"""

from .browser import BrowserNotFoundError, PageReport, find_chromium, open_page
from .static_page import StaticWindow, static_visualizer, write_page

__all__ = ["StaticWindow", "static_visualizer", "write_page", "BrowserNotFoundError",
           "PageReport", "find_chromium", "open_page"]
