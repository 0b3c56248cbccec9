"""The suite's own guard (tests/conftest.py): a test that leaves the process changed (a
signal handler, an environment variable, the working directory, logging, a thread) fails by
name, and the tests after it find the process as it was."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest_plugins = ["pytester"]

GUARD = Path(__file__).resolve().parents[1] / "conftest.py"

LEAKS = """
import logging, os, signal, threading, time

def test_ignores_sigint():
    signal.signal(signal.SIGINT, signal.SIG_IGN)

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
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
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
