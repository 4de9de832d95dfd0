import os
from pathlib import Path

# One on-disk XLA compilation cache for the run (both workers, and the subprocesses the tests
# start, through the environment): a function compiled by one test is loaded by the next.
# Compiled code is the same either way, so results are too; the cache only saves time.
CACHE = Path(__file__).resolve().parents[1] / ".jax_cache"
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(CACHE))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.3")

import jax  # noqa: E402
from hypothesis import settings  # noqa: E402

jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
jax.config.update(
    "jax_persistent_cache_min_compile_time_secs", float(os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"])
)

# Deterministic property tests: same examples on every run and machine. `make test` runs 5
# examples per property (it must answer within 6 minutes on 2 cores); `make test-all`
# (JAXHEAT_HYPOTHESIS=full) runs 50.
settings.register_profile("ci", max_examples=5, deadline=None, derandomize=True)
settings.register_profile("full", max_examples=50, deadline=None, derandomize=True)
settings.load_profile(os.environ.get("JAXHEAT_HYPOTHESIS", "ci"))
