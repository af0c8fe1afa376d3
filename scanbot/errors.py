"""One base error for everything the user can fix, and a few subclasses.

Every message names the cause and the fix; the CLI prints it without a traceback and exits 2.
"""


class ScanbotError(Exception):
    """Base class of all errors caused by bad input or an impossible request."""


class ConfigError(ScanbotError):
    """A scenario file is missing, malformed, or holds an unknown key or a bad value."""


class ModelError(ScanbotError):
    """An object model is unknown, its mesh file is missing, or models_info.json is malformed."""


class IKError(ScanbotError):
    """A requested view pose cannot be reached by the arm."""


class ScanError(ScanbotError):
    """A scan produced nothing usable (for example the camera never saw the object)."""


class BagError(ScanbotError):
    """A ROS 2 bag cannot be read as a scan (a topic missing, streams out of step, an encoding
    scanbot does not decode)."""


class OutputError(ScanbotError):
    """An output location cannot be used (for example it holds a different result)."""


class CalibrationError(ScanbotError):
    """Hand-eye calibration cannot be solved (for example too few usable board views)."""


class ReconstructionError(ScanbotError):
    """No usable object points in any keyframe."""


class ScanbotWarning(UserWarning):
    """Something the user should know and can fix, though the work goes on (a model fixed up on
    load, a value computed for them); the CLI prints it as one 'warning:' line."""


def parse_name_list(text: str, known, what: str) -> list[str]:
    """Comma-separated names, each one of ``known``; ``what`` names the kind in the message
    (e.g. "estimator(s)")."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in known]
    if unknown or not names:
        raise ScanbotError(
            f"unknown {what} {', '.join(unknown) or '(none given)'}: choose from {', '.join(sorted(known))}"
        )
    return names
