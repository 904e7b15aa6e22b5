"""Shared pytest settings for the Python reference checks."""

import logging

# The official xArm SDK's report thread logs after the interpreter has closed its streams at
# exit; don't print a traceback for that after the test summary.
logging.raiseExceptions = False
