"""Development tools of the checkout, shared by ``tests/`` and ``scripts/`` (never shipped).

- :mod:`tools.browser`: ``studio serve`` in a subprocess, headless Chromium, page coordinates of
  a 3D point;
- :mod:`tools.soak`: thousands of random dashboard edits through the real GUI handles.
"""
