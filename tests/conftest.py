import os

from hypothesis import settings

# Deterministic property tests: same examples on every run and machine. `make test` runs 10
# examples per property; `make test-all` (JAXHEAT_HYPOTHESIS=full) runs 50.
settings.register_profile("ci", max_examples=10, deadline=None, derandomize=True)
settings.register_profile("full", max_examples=50, deadline=None, derandomize=True)
settings.load_profile(os.environ.get("JAXHEAT_HYPOTHESIS", "ci"))
