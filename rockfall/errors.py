"""One exception type for every bad-input message the tracer gives."""


class RockfallInputError(ValueError):
    """Bad input: the message names the parameter (or raster) and the allowed range."""
