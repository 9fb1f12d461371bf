"""The Makefile's `NAME := value` defaults, read the way make would see them on a plain `make`."""
import re
from pathlib import Path

MAKEFILE = Path(__file__).resolve().parents[1] / "Makefile"


def makefile_var(name: str) -> str:
    """The value of `name := ...` in the Makefile (KeyError if it has none)."""
    m = re.search(rf"^{re.escape(name)} +:= *(.*?) *$", MAKEFILE.read_text(), re.M)
    if m is None:
        raise KeyError(f"the Makefile sets no {name} :=")
    return m.group(1)


def adapt_batches() -> list[str]:
    """The adaptive batches the default pipeline trains on (ADAPT_BATCHES)."""
    return makefile_var("ADAPT_BATCHES").split()
