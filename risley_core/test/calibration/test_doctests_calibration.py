"""The calibration's documented examples (numpydoc `Examples`) run and print what they say."""

import doctest
import importlib

import pytest

# The modules of risley_core.calibration whose docstrings hold examples.
MODULES = ['risley_core.calibration.fitting']


@pytest.mark.parametrize('name', MODULES)
def test_the_examples_of_the_calibration_print_what_their_docstrings_say(name):
    """Run every example of module `name` with doctest: at least one, and none failing."""
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0, f'{name} has no example to run'
    assert result.failed == 0, (
        f'{result.failed} of {result.attempted} examples of {name} failed (doctest output above)'
    )
