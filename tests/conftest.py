"""Shared test set-up: Qt runs offscreen unless the caller chose a platform (xcb under Xvfb)."""

import os
import tempfile

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
# Settings and default session folders go to a throw-away home, never the user's real one.
_home = tempfile.mkdtemp(prefix="sarco-test-home-")
os.environ["XDG_CONFIG_HOME"] = os.path.join(_home, "config")
os.environ["XDG_DATA_HOME"] = os.path.join(_home, "data")
