"""The capture lane: a second planner's process for capture regions and capturing cells.

Capturing cells take seconds to a minute, and some of their steps (capture
regions, basins) cannot stop inside. In the planner's own process an edit
would wait behind them; here the window kills the lane when the part changes
(:meth:`app.gui.jobs.PlannerClient.kill_for`) and the planner's process never
sees capturing work, so exact cells come as soon as before. Same loop and
protocol as :mod:`app.service.process`; it answers only
:class:`~app.service.protocol.CapturingRequest`.
"""
from __future__ import annotations

import sys

from app.service import process
from app.service import protocol as p

__all__ = ["HANDLERS", "main"]

HANDLERS = {p.CapturingRequest: process._capturing}


def main(argv=None) -> int:
    """``python -m app.service.capture_lane READ_FD WRITE_FD`` (started by the GUI)."""
    return process.main(argv, HANDLERS)


if __name__ == "__main__":
    sys.exit(main())
