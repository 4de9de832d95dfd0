import os

import jax
import pytest

jax.config.update("jax_default_prng_impl", "threefry2x32")

from hypothesis import settings

settings.register_profile("ci", max_examples=25, deadline=None, derandomize=True)
settings.load_profile("ci")
