"""Errors a user can cause. The CLI prints them as one line, without a traceback."""


import re

_CONTROL = re.compile(r"[\x00-\x1f\x7f]")


def one_line(text: str) -> str:
    """`text` with newlines and other control characters escaped (\\n, \\x00): one line."""
    return _CONTROL.sub(lambda m: m[0].encode("unicode_escape").decode("ascii"), text)


class RigError(Exception):
    """A problem the user can fix: the message names what was wrong and where (one line:
    control characters in names or values the user gave are escaped)."""

    exit_code = 2

    def __init__(self, message: object = "") -> None:
        super().__init__(one_line(str(message)))


class ProfileError(RigError):
    """An invalid profile: the message starts with `file: key.path:`."""


class ModelFileError(RigError):
    """A model file that is missing, corrupt or does not fit the profile."""


class RecordingError(RigError):
    """An MCAP recording that is missing, truncated or not from this rig."""


class PhysicsError(RigError):
    """The simulation produced NaN/inf or MuJoCo raised a warning."""

    exit_code = 3
