from hypothesis import settings

# Deterministic property tests: same examples on every run and machine.
settings.register_profile("ci", max_examples=25, deadline=None, derandomize=True)
settings.load_profile("ci")
