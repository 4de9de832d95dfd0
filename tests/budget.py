"""How many examples a property test runs: fewer in `make test`, all in `make test-all`
(``JAXHEAT_HYPOTHESIS=full``). The examples are derandomized, so each run draws the same ones."""

import os

FULL = os.environ.get("JAXHEAT_HYPOTHESIS") == "full"


def examples(n: int) -> int:
    """``n`` in the full run, a third of it (at least 4) in the fast tier."""
    return n if FULL else max(4, n // 3)
