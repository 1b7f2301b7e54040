"""Wall-time limits of the tests, in one place. They are generous on purpose: they bound a hung
test, they do not measure speed, and a loaded machine (parallel test runs on two cores) must not
trip them. ``ANTISLIP_TEST_TIMEOUT_SCALE`` (default 1) multiplies every one.

A timeout that is the subject of a test (the plant's ``command_timeout`` in a fail-safe test,
a "stopped within 2.5 s") is not here: it stays where it is tested.
"""
from __future__ import annotations

import os

SCALE = float(os.environ.get("ANTISLIP_TEST_TIMEOUT_SCALE", "1"))

DOMAIN_WAIT = 600.0 * SCALE
"""For a free ROS domain while every one is held by other runs."""
