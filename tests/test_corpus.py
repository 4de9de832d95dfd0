"""Refactors keep every result bit for bit: the saved corpus (tests/corpus) is recomputed and compared.

Under another jax/jaxlib version than the one that built the corpus, XLA may round
differently: the comparison then allows 1e-5 relative and says so.
"""

import jax
import numpy as np
import pytest

from tests.corpus import cases


@pytest.fixture(scope="module")
def saved():
    with np.load(cases.RESULTS, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


# The saved policies run in the fast tier; every controller and the PPO updates (90 s) in `make test-all`.
@pytest.mark.parametrize(
    "group", [pytest.param(g, marks=[] if g == "policies" else [pytest.mark.slow]) for g in sorted(cases.CASES)]
)
def test_results_equal_the_saved_corpus_bit_for_bit(saved, group):
    now = cases.CASES[group]()
    expected = {k: v for k, v in saved.items() if k.split("/")[0].startswith(_prefixes(group))}
    assert sorted(now) == sorted(expected), "the corpus's cases changed: rebuild it with tests/corpus/build.py"
    same_versions = str(saved["versions/jax"]) == jax.__version__
    differ = []
    for name, want in expected.items():
        got = np.asarray(now[name])
        equal = (
            np.array_equal(got, want, equal_nan=True)
            if same_versions
            else np.allclose(got, want, rtol=1e-5, atol=1e-7, equal_nan=True)
        )
        if not equal or got.dtype != want.dtype:
            differ.append(name)
    assert not differ, f"{len(differ)} result arrays changed, e.g. {differ[:5]}"


def _prefixes(group: str) -> tuple:
    return {
        "policies": ("policy-",),
        "ppo_updates": ("ppo-",),
        "controllers": ("paper-", "wide-", "tariff-", "daily-"),
    }[group]
