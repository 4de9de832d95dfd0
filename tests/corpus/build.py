"""Build the result corpus once, on the code whose results it pins: ``python tests/corpus/build.py``.

``--policies`` trains the tiny saved policies again first (they are committed; retraining
changes every policy case). Run it only when a change is meant to change results, and say
why in the commit.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import jax
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from tests.corpus import cases  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--policies", action="store_true", help="train the saved policies again first")
    args = parser.parse_args()
    if args.policies or not cases.POLICIES.exists():
        cases.train_policies()
    arrays = {}
    for name, run in cases.CASES.items():
        found = run()
        print(f"{name}: {len(found)} arrays")
        arrays.update(found)
    arrays["versions/jax"] = np.array(jax.__version__)
    np.savez_compressed(cases.RESULTS, **arrays)
    print(f"wrote {cases.RESULTS} ({cases.RESULTS.stat().st_size:,} bytes, {len(arrays)} arrays)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
