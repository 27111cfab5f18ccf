"""One exception family for the package.

Every error says what was wrong and what to do about it; the CLI prints the
message on one line and exits with code 2.
"""

__all__ = [
    "EstimatorError",
    "BatchInputError",
    "InputValueError",
    "NoSunSignalError",
    "DecodeError",
    "UnsupportedFormatError",
    "NonLinearInputError",
    "RegionError",
    "SegmentationError",
    "OutputExistsError",
    "Interrupted",
]


class EstimatorError(ValueError):
    """Base class of every error this package raises on purpose."""


class InputValueError(EstimatorError):
    """A number is outside the domain of a formula (negative, NaN, >= 90 deg ...)."""


class NoSunSignalError(EstimatorError):
    """The lit/shadow ratio carries no sun signal (the shadow is not darker)."""


class DecodeError(EstimatorError):
    """An image file is missing, unreadable, corrupt, empty or unusable."""


class UnsupportedFormatError(DecodeError):
    """The file format is not one the decoder reads."""


class NonLinearInputError(DecodeError):
    """The file is display encoded (JPEG, PNG): pixel values are not linear."""


class RegionError(EstimatorError):
    """A lit or shadow region is malformed, empty, outside the image or overlapping."""


class SegmentationError(RegionError):
    """Automatic region finding found no clear lit/shadow structure."""


class OutputExistsError(EstimatorError):
    """An output file exists and ``force`` was not given."""


class Interrupted(KeyboardInterrupt):
    """SIGTERM or SIGHUP arrived: unwinds like Ctrl-C so temporary files are removed.

    Not an :class:`EstimatorError`: nothing was wrong with the input.
    """

    def __init__(self, signum):
        super().__init__(signum)
        self.signum = signum


class BatchInputError(EstimatorError):
    """The batch's inputs or options cannot be used (exit 2)."""
