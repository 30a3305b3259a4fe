"""scripts/mutation_check.py's table stays current: each mutation applies, its tests exist."""

import importlib.util
import sys

import pytest
from suite import ROOT

spec = importlib.util.spec_from_file_location('mutation_check',
                                              ROOT / 'scripts' / 'mutation_check.py')
mutation_check = importlib.util.module_from_spec(spec)
sys.modules['mutation_check'] = mutation_check  # (dataclasses look their module up there)
spec.loader.exec_module(mutation_check)
MUTATIONS = mutation_check.MUTATIONS


@pytest.mark.parametrize('m', MUTATIONS, ids=lambda m: m.name)
def test_each_mutation_applies_once_and_names_tests_that_exist(m):
    """Each old text occurs once in its file (so the check breaks what it says) and changes it."""
    text = (ROOT / m.path).read_text()
    assert mutation_check.mutated(text, m) != text
    files = [t for t in m.tests if not t.startswith('-') and '/' in t]
    assert files and all((ROOT / f).is_file() for f in files), m.tests


def test_a_mutation_whose_text_is_gone_is_named():
    """A table entry the code moved away from is refused with its name and file."""
    m = MUTATIONS[0]
    with pytest.raises(ValueError, match=f'{m.name}: .* occurs 0 times in {m.path}'):
        mutation_check.mutated('nothing of it', m)


def test_names_are_unique():
    names = [m.name for m in MUTATIONS]
    assert len(names) == len(set(names))
