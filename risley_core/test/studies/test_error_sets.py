"""Error sets as data: a bench's own suspected errors in a parameter file."""

import pytest
from risley_core.config import ERROR_SPECS
from risley_core.studies import error_set, error_set_label, ERROR_SETS, REALISTIC_ERRORS


def _file(tmp_path, body, name='my_bench.yaml'):
    path = tmp_path / name
    path.write_text('/**:\n  ros__parameters:\n' + ''.join(f'    {line}\n' for line in body))
    return path


def test_a_set_by_name_and_a_file_of_errors_values(tmp_path):
    assert error_set('realistic') == REALISTIC_ERRORS
    assert error_set('realistic') is not ERROR_SETS['realistic']  # a copy to change
    path = _file(tmp_path, ['errors.wedge_angle_deg: 0.05', 'errors.principal_point: [3, -2]'])
    values = error_set(str(path))
    assert values == {'errors.wedge_angle_deg': 0.05, 'errors.principal_point': [3.0, -2.0]}
    assert all(isinstance(v, float) for v in values['errors.principal_point'])
    assert error_set_label(str(path)) == 'my_bench' and error_set_label('bench') == 'bench'
    # every set of the module is made of the sim's errors.* (and its exposure)
    names = {spec.name for spec in ERROR_SPECS}
    for values in ERROR_SETS.values():
        assert set(values) - names <= {'sim.exposure_time'}


@pytest.mark.parametrize('body, words', [
    (['errors.wedge_angle: 0.05'], ['errors.wedge_angle not errors of the simulated bench',
                                    'errors.wedge_angle_deg']),
    (['errors.refractive_index: 0.5'], ["parameter 'errors.refractive_index' = 0.5",
                                        '[-0.2, 0.2]']),
    (['errors.principal_point: [1.0]'], ["parameter 'errors.principal_point'"]),
    ([], ['no errors.* values']),
])
def test_a_file_with_a_wrong_key_or_value_is_refused_naming_it(tmp_path, body, words):
    path = _file(tmp_path, body or ['{}'])
    if not body:
        path.write_text('/**:\n  ros__parameters: {}\n')
    with pytest.raises(ValueError) as err:
        error_set(str(path))
    for word in words:
        assert word in str(err.value), str(err.value)
    assert str(path) in str(err.value)


def test_neither_a_name_nor_a_file(tmp_path):
    with pytest.raises(ValueError, match='neither an error set .*bench, realistic'):
        error_set(str(tmp_path / 'nope.yaml'))
