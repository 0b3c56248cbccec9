"""``gcf-mesh ARGS`` run in the test's own process, through the object the console script
calls (``gcf_mesh.cli:app``), for the fast tier.

A subprocess costs each call about a second and a half of CPU on this machine (the
interpreter, the package, numba and the compiled kernels loaded again: measured in
``docs/testing.md``); in process, an xdist worker loads them once. What a subprocess
would add, the console script and ``python -m gcf_mesh``, is what the integration tier and
the documentation's examples run (``tests/docs_examples.py``: bash with ``gcf-mesh`` on the
``PATH``). The result has a subprocess's shape, so a test reads ``returncode``, ``stdout``
and ``stderr`` either way.
"""

from __future__ import annotations

import contextlib
import io
import subprocess
from pathlib import Path

from gcf_mesh.cli import app


def gcf_mesh(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    """Run ``gcf-mesh ARGS`` (from ``cwd`` if given) and return its exit code and outputs.

    An exception the CLI does not turn into an exit code fails the test with its traceback
    (a subprocess would have printed it and exited 1)."""
    out, err = io.StringIO(), io.StringIO()
    chdir = contextlib.chdir(cwd) if cwd is not None else contextlib.nullcontext()
    with chdir, contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            app(list(args), prog_name="gcf-mesh")
            code: object = 0
        except SystemExit as exit_:
            code = exit_.code
    returncode = code if isinstance(code, int) else (0 if code is None else 1)
    return subprocess.CompletedProcess(
        ["gcf-mesh", *args], returncode, out.getvalue(), err.getvalue()
    )
