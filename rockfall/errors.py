"""One exception type for every bad-input message the tracer gives (the shared rockfrag InputError)."""
from rockfrag.validation import InputError


class RockfallInputError(InputError):
    """Bad input: the message names the parameter (or raster) and the allowed range."""
