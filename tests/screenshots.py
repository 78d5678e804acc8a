"""Headless-Chromium screenshots of Meshcat pages and what they show (shared by tests).

A page is compared with a reference page rendered alike (an empty scene, or the same scene
with the model hidden): the pixels that differ are what the page adds.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

#: Screenshot size (pixels): width, height.
WINDOW = (800, 600)


def screenshot(html: Path, png: Path, tmp_path: Path) -> None:
    """Render ``html`` in headless Chromium into ``png`` (skips when Chromium is missing)."""
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        pytest.skip("Debian's chromium is not installed (apt-get install chromium)")
    # The shot is taken when the page has loaded (``--timeout`` caps the wait). With
    # ``--virtual-time-budget`` instead, 4 starts in 10 on the walk's recording (its
    # animation playing) hung without writing the shot, with the old and the new headless
    # mode alike; with ``--timeout``, none in 20, in 1.5-3 s each. The tries remain for a
    # loaded machine (a render there took 20 s).
    for attempt, timeout in enumerate((25, 25, 30, 45, 90), start=1):
        cmd = [
            chromium,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            f"--user-data-dir={tmp_path / f'chromium-profile-{attempt}'}",
            f"--screenshot={png}",
            f"--window-size={WINDOW[0]},{WINDOW[1]}",
            "--timeout=6000",
            Path(html).resolve().as_uri(),
        ]
        try:
            subprocess.run(cmd, check=True, capture_output=True, timeout=timeout)
            return
        except subprocess.TimeoutExpired:
            if attempt == 5:
                raise


def changed_pixels(png: Path, reference_png: Path) -> np.ndarray:
    """``(H, W)`` bool: pixels whose colour differs from the reference screenshot's by more
    than 0.15 (sum over RGB in [0, 1])."""
    import matplotlib.image as mpimg

    image = mpimg.imread(png)[..., :3].astype(float)
    reference = mpimg.imread(reference_png)[..., :3].astype(float)
    return np.abs(image - reference).sum(axis=2) > 0.15


def changed_pixel_fraction(png: Path, reference_png: Path) -> float:
    """Fraction of the pixels that differ from the reference screenshot."""
    return float(np.mean(changed_pixels(png, reference_png)))


def filled_height_fraction(mask: np.ndarray, min_pixels: int = 3) -> float:
    """Fraction of the frame's height between the top and bottom rows holding at least
    ``min_pixels`` changed pixels (0 when none does)."""
    rows = np.flatnonzero(mask.sum(axis=1) >= min_pixels)
    return 0.0 if len(rows) == 0 else float((rows[-1] - rows[0] + 1) / mask.shape[0])
