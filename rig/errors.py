"""Errors a user can cause. The CLI prints them as one line, without a traceback."""


class RigError(Exception):
    """A problem the user can fix: the message names what was wrong and where."""

    exit_code = 2


class ProfileError(RigError):
    """An invalid profile: the message starts with `file: key.path:`."""


class ModelFileError(RigError):
    """A model file that is missing, corrupt or does not fit the profile."""


class RecordingError(RigError):
    """An MCAP recording that is missing, truncated or not from this rig."""


class PhysicsError(RigError):
    """The simulation produced NaN/inf or MuJoCo raised a warning."""

    exit_code = 3
