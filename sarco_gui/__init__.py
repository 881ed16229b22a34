"""sarco_gui: a robotic ultrasound scanner for sarcopenia screening.

Subpackages, in the direction data flows: ``core`` (geometry, fitting, kinematics; numpy and
scipy only),
``devices`` (protocols, drivers, simulated twins), ``engine`` (the scan state machine), ``store``
(sessions on disk), ``analysis`` (measurements), ``gui`` (the only place Qt is imported).
"""

__version__ = "0.1.0"
