"""The suite's own guard (tests/conftest.py): a test that leaves the process changed (a
signal handler, an environment variable, the working directory, logging, a thread) fails by
name, and the tests after it find the process as it was."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest_plugins = ["pytester"]

GUARD = Path(__file__).resolve().parents[1] / "conftest.py"

# A handler of its own, not SIG_IGN: a suite started in the background of a shell without job
# control (`cmd &` in a script) begins with SIGINT ignored, and setting SIG_IGN again would
# change nothing. The last test compares with what the session began with, for that reason.
LEAKS = """
import logging, os, signal, threading, time

AT_START = signal.getsignal(signal.SIGINT)

def test_changes_the_sigint_handler():
    signal.signal(signal.SIGINT, lambda signum, frame: None)

def test_sets_a_variable():
    os.environ["GCF_MESH_LEAK"] = "1"

def test_changes_directory(tmp_path):
    os.chdir(tmp_path)

def test_disables_logging():
    logging.disable(logging.CRITICAL)

def test_leaves_a_thread():
    stop = threading.Event()
    threading.Thread(target=stop.wait, args=(8,), name="left-behind", daemon=True).start()

def test_after_them_finds_the_process_as_it_was():
    assert signal.getsignal(signal.SIGINT) is AT_START
    assert "GCF_MESH_LEAK" not in os.environ
    assert logging.root.manager.disable == logging.NOTSET
"""


def test_a_test_that_leaves_the_process_changed_fails_by_name(pytester: pytest.Pytester) -> None:
    pytester.makeconftest(GUARD.read_text())
    pytester.makepyfile(test_leaks=LEAKS)
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-p", "no:xdist")
    result.assert_outcomes(passed=6, errors=5)
    out = result.stdout.str()
    for leak in (
        "the handler of SIGINT",
        "the environment variable GCF_MESH_LEAK: None -> '1'",
        "the working directory",
        "logging.disable: 0 -> 50",
        "threads still running: left-behind",
    ):
        assert leak in out, leak


MODULE_LEAK = """
import signal
import pytest

@pytest.fixture(scope="module")
def handles_sigint_for_the_module():
    before = signal.signal(signal.SIGINT, lambda signum, frame: None)
    yield
    signal.signal(signal.SIGINT, before)

def test_first():
    pass

def test_under_a_module_fixture(handles_sigint_for_the_module):
    pass
"""


def test_a_handler_a_module_fixture_changed_fails_the_next_test_naming_the_last(
    pytester: pytest.Pytester,
) -> None:
    """A module-scoped fixture's setup runs outside the per-test check: the test it sets up
    finds the handler changed since the first test began, fails, and names the test before."""
    pytester.makeconftest(GUARD.read_text())
    pytester.makepyfile(test_module_leak=MODULE_LEAK)
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-p", "no:xdist")
    result.assert_outcomes(passed=1, errors=1)
    out = result.stdout.str()
    assert "the process was changed between tests, after test_module_leak.py::test_first" in out
    assert "the handler of SIGINT" in out
