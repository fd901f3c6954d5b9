"""The signals that stop a cairn command: one home for the command line and the long-lived commands."""

from __future__ import annotations

import signal

STOP_SIGNALS: frozenset[signal.Signals] = frozenset({signal.SIGINT, signal.SIGTERM})
"""SIGINT and SIGTERM: a one-shot command ends as after Ctrl-C, a long-lived one stops cleanly."""
