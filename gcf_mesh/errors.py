"""The project's exceptions: a small tree that subclasses the builtins."""

from __future__ import annotations

__all__ = ["GcfMeshError", "ScenarioError"]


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
