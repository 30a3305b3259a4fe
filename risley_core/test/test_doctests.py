"""
The Examples in the docstrings of the main entry points run and show what they print.

`doctest` runs every example of the modules below and compares its output; each entry point
listed must have examples, so removing them fails too.
"""

import doctest
import importlib

import pytest

# module -> the entry points whose docstrings must hold examples
ENTRY_POINTS = {
    'risley_core.optics.trace': ['trace', 'locate'],
    'risley_core.optics.solve': ['Solver.solve'],
    'risley_core.hardware.protocol': ['encode_ping', 'encode_setpoint', 'decode_frame'],
}


def doctests_of(module_name):
    """Return {name below the module: DocTest} of the module's docstrings with examples."""
    module = importlib.import_module(module_name)
    tests = doctest.DocTestFinder(exclude_empty=True).find(module, module_name)
    return {t.name.removeprefix(module_name + '.'): t for t in tests if t.examples}


@pytest.mark.parametrize('module_name', sorted(ENTRY_POINTS))
def test_the_examples_run_and_print_what_they_show(module_name):
    """Every example of the module gives the output written under it."""
    tests = doctests_of(module_name)
    assert tests, f'{module_name} has no examples'
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
    report = []
    for test in tests.values():
        runner.run(test, out=report.append)
    assert runner.summarize(verbose=False).failed == 0, ''.join(report)


@pytest.mark.parametrize(
    'module_name, entry',
    [(module, entry) for module, entries in sorted(ENTRY_POINTS.items()) for entry in entries],
)
def test_each_entry_point_has_examples(module_name, entry):
    """The docstring of each listed entry point holds at least one example."""
    assert entry in doctests_of(module_name), f'{module_name}.{entry} has no Examples'
