"""Progress bars for long work (demo generation, training, evaluation, simulation)."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterable
from typing import TypeVar

from tqdm import tqdm

T = TypeVar("T")


def progress(
    iterable: Iterable[T] | None, desc: str, total: int | None = None, enabled: bool = True
):
    """Wrap ``iterable`` in a progress bar on stderr (None: a bar counted by ``update``).

    Disabled when ``enabled`` is false or ``DRAKE_MANIFOLD_NO_PROGRESS`` is set (tests, CI logs).
    """
    disable = not enabled or bool(os.environ.get("DRAKE_MANIFOLD_NO_PROGRESS"))
    return tqdm(iterable, desc=desc, total=total, disable=disable, file=sys.stderr, leave=False)
