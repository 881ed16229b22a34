"""Errors of the scan engine."""

from sarco_gui.errors import SarcoError


class ScanPlanError(SarcoError):
    """The fitted arcs cannot be swept within the device's workspace."""
