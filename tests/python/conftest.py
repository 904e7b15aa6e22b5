"""Shared pytest settings for the Python reference checks."""

import logging

import pytest

# The official xArm SDK's report thread logs after the interpreter has closed its streams at
# exit; don't print a traceback for that after the test summary.
logging.raiseExceptions = False


@pytest.fixture(scope="module")
def xarm_emulator():
    """One `unibidex xarm-emulator` per test module (xarm_emulator.py), closed after it."""
    from xarm_emulator import Emulator

    e = Emulator()
    yield e
    e.close()
