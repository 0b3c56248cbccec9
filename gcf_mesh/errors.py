"""The project's exceptions (a small tree that subclasses the builtins) and the exit codes
of every command and process, defined once here."""

from __future__ import annotations

__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_CONVERGED",
    "EXIT_INTERRUPTED",
    "EXIT_NOT_CONVERGED",
    "EXIT_RUNTIME",
    "GcfMeshError",
    "RecordingError",
    "ScenarioError",
]

EXIT_CONVERGED = 0
"""The run (or command) finished; for a run, its formation converged."""
EXIT_NOT_CONVERGED = 1
"""The run finished and its formation did not converge."""
EXIT_BAD_INPUT = 2
"""Bad input (a scenario, an option, a file): nothing was started."""
EXIT_RUNTIME = 3
"""The run failed: a process could not start, connect or record, or the mesh never came up."""
EXIT_INTERRUPTED = 130
"""Stopped by Ctrl-C or SIGTERM (128 + SIGINT, the shell's convention)."""


class GcfMeshError(Exception):
    """Base class of every error gcf-mesh raises on purpose."""


class ScenarioError(GcfMeshError, ValueError):
    """A scenario file that cannot be used: names the file, the field and what was expected.

    ``str(err)`` is one line, ``"<file>: <field>: <message>"``.
    """

    def __init__(self, source: str, field: str, message: str) -> None:
        self.source = source
        self.field = field
        self.message = message
        where = f"{source}: {field}" if field else source
        super().__init__(f"{where}: {message}")


class RecordingError(GcfMeshError, ValueError):
    """A recording that cannot be read or has no such table: missing, not an MCAP file, not
    a gcf-mesh recording, or an unknown topic. ``str(err)`` is one line naming the file."""
