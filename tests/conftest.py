"""Test-suite settings: property tests are derandomised so that CI is reproducible."""

from hypothesis import settings

settings.register_profile("qpmpc", derandomize=True, deadline=None, print_blob=True)
settings.load_profile("qpmpc")
