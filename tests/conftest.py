"""Shared test set-up: Qt runs offscreen unless the caller chose a platform (xcb under Xvfb)."""

import os

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
