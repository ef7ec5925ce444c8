"""Logging of the service: job state changes as one JSON object per line (logger ``frde.jobs``),
everything else as plain text, all on stderr."""

from __future__ import annotations

import logging
import sys


def configure(verbose: int = 0) -> None:
    """Idempotent: set up stderr handlers for the service loggers in this process."""
    jobs = logging.getLogger("frde.jobs")
    if not any(getattr(h, "_frde", False) for h in jobs.handlers):
        h = logging.StreamHandler(sys.stderr)
        h.setFormatter(logging.Formatter("%(message)s"))
        h._frde = True
        jobs.addHandler(h)
        jobs.propagate = False
    jobs.setLevel(logging.INFO)
    root = logging.getLogger()
    if not root.handlers:
        logging.basicConfig(
            stream=sys.stderr, format="%(asctime)s %(levelname)s %(name)s: %(message)s"
        )
    level = logging.INFO if verbose <= 1 else logging.DEBUG
    logging.getLogger("frde").setLevel(level)
