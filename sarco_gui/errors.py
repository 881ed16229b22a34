"""Typed errors. Each carries a message a clinician or engineer can read on one line.

The CLI and GUI show ``str(error)``; the log keeps the traceback.
"""


class SarcoError(Exception):
    """Base class of every error this package raises on purpose."""


class FitError(SarcoError, ValueError):
    """Circle or arc fitting cannot give a meaningful answer for these points."""


class EmptyBandError(FitError):
    """No point of the captured clouds lies in the band around the scan plane."""


class CloudError(SarcoError, ValueError):
    """A point cloud has the wrong shape or type."""


class InputFileError(SarcoError, ValueError):
    """A file given by the user cannot be read or has the wrong content."""


class ReliabilityError(SarcoError, ValueError):
    """A table of raters' values cannot give a reliability statistic: fewer than 2 raters or 2
    complete targets, a cell that is not a finite number, no variance."""


class ConfigError(SarcoError, ValueError):
    """A configuration value is missing, of the wrong type or out of range."""


class DeviceError(SarcoError):
    """A device could not be opened, or stopped answering.

    ``device`` is the :class:`~sarco_gui.vocabulary.DeviceKind` it concerns, where the raiser
    knows it (every driver does): fault records and the device lights read it, never the
    message's wording.
    """

    def __init__(self, message: str, device: str | None = None) -> None:
        super().__init__(message)
        self.device = device


class ProtocolError(DeviceError):
    """Bytes from a device do not follow its protocol (corrupt, truncated, out of sequence)."""


class SessionFormatError(SarcoError):
    """A session folder on disk is damaged or of an unknown format."""


class CatalogError(SarcoError):
    """The catalog of a sessions root (``catalog.sqlite``) cannot be used, or an action on it
    (move to trash, restore, record an export) cannot be done; the message says which."""


class TargetError(SarcoError):
    """A calibration target is not where a procedure needs it: a board not visible or too
    little of it seen, a cylinder that is not there."""
