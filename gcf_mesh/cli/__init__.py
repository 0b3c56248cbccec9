"""The ``gcf-mesh`` command line: each module registers its commands on one app
(:mod:`~gcf_mesh.cli.root`), in the order ``gcf-mesh -h`` lists them.

- :mod:`~gcf_mesh.cli.scenarios`: ``init``, ``schema``, ``validate``, ``topology``
- :mod:`~gcf_mesh.cli.runs`: ``sim``, ``up``
- :mod:`~gcf_mesh.cli.mesh`: ``router``, ``certs``, ``robot``, ``formation``, ``view``,
  ``ros2``
- :mod:`~gcf_mesh.cli.recordings`: ``analyze``, ``recover``, ``layout``
- :mod:`~gcf_mesh.cli.studies`: ``sweep``

A command only reads and checks its options and prints: the work is the package's (what
it prints, :mod:`gcf_mesh.analysis.report`; what may be listened on,
:mod:`gcf_mesh.security`; a study, :mod:`gcf_mesh.sweep`).

Exit codes: 0 success (for runs: the formation converged), 1 a run that did not converge,
2 bad input (a one-line message naming the file and the field; no traceback, no process
started). Usage errors (a missing argument, an option that is not a number) are one line
too: ``gcf-mesh: error: ...``.
"""

from __future__ import annotations

import sys

from gcf_mesh.cli.root import app
from gcf_mesh.cli_examples import EXAMPLES, epilog

# Each registers its commands as it is imported: this order is the help's.
# isort: off
from gcf_mesh.cli import scenarios  # noqa: F401
from gcf_mesh.cli import runs  # noqa: F401
from gcf_mesh.cli import mesh  # noqa: F401
from gcf_mesh.cli import recordings  # noqa: F401
from gcf_mesh.cli import studies  # noqa: F401

# isort: on

__all__ = ["app", "main"]


def _end_each_help_with_its_examples() -> None:
    """Each command's help ends with its examples (:data:`~gcf_mesh.cli_examples.EXAMPLES`)."""
    for info in app.registered_commands:
        callback_name = info.callback.__name__ if info.callback is not None else ""
        name = info.name or callback_name.replace("_", "-")
        if name in EXAMPLES:
            info.epilog = epilog(name)


_end_each_help_with_its_examples()


def main() -> None:
    """Entry point for ``python -m gcf_mesh``."""
    sys.exit(app())
