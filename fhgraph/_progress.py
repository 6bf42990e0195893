"""A minimal progress bar on stderr, drawn only when stderr is a terminal."""

from __future__ import annotations

import sys

__all__ = ["draw"]


def draw(done: int, total: int, label: str, enabled: bool = True) -> None:
    """Draw ``label [#####.....] done/total`` in place; a newline when done == total."""
    if not (enabled and sys.stderr.isatty()):
        return
    k = int(30 * done / max(total, 1))
    sys.stderr.write(f"\r{label} [{'#' * k}{'.' * (30 - k)}] {done}/{total}")
    if done == total:
        sys.stderr.write("\n")
    sys.stderr.flush()
