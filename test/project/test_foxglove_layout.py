"""config/foxglove_layout.json: a Foxglove layout whose every topic and field the graph has."""

import json
from pathlib import Path
import re

from ament_index_python.packages import get_package_share_directory
from diagnostic_msgs.msg import DiagnosticArray
import foxglove.layouts as fl
import pytest
from risley_msgs.msg import TrackerObservation
from sensor_msgs.msg import Image, JointState
from suite import ROOT

LAYOUT = ROOT / 'config' / 'foxglove_layout.json'
NODE_SOURCES = [*ROOT.glob('risley_*_node/risley_*_node/*.py'),
                *ROOT.glob('risley_ros/risley_ros/*.py')]
TYPES = {'Image': Image, 'TrackerObservation': TrackerObservation, 'JointState': JointState,
         'DiagnosticArray': DiagnosticArray}


def graph_topics() -> dict[str, str]:
    """Return topic -> message type name of every publisher the nodes create (root namespace)."""
    found = {}
    for path in NODE_SOURCES:
        for kind, name in re.findall(r"create_publisher\(\s*(\w+),\s*'([^']+)'", path.read_text()):
            found['/' + name.lstrip('/')] = kind
    return found


def panels(tree):
    """Yield the panel ids of a layout's mosaic tree (a panel id, or first/second splits)."""
    if isinstance(tree, str):
        yield tree
    else:
        assert tree['direction'] in ('row', 'column'), tree
        yield from panels(tree['first'])
        yield from panels(tree['second'])


def topic_paths(layout):
    """Yield (panel id, topic, field path) of every message path the layout names."""
    for pid, config in layout['configById'].items():
        names = [config['imageMode']['imageTopic']] if 'imageMode' in config else []
        names += [config['topicPath']] if 'topicPath' in config else []
        names += [p['value'] for p in config.get('paths', [])]
        for name in names:
            topic, _, field = name.partition('.')
            yield pid, topic, field


@pytest.fixture(scope='module')
def layout():
    return json.loads(LAYOUT.read_text())


def test_the_layout_is_a_foxglove_layout_file(layout):
    # The shape the Foxglove app exports and imports: panels by id, and the mosaic tree.
    assert {'configById', 'layout', 'globalVariables', 'userNodes'} <= set(layout)
    ids = list(panels(layout['layout']))
    assert sorted(ids) == sorted(layout['configById']), 'a panel without config or place'
    assert {i.split('!')[0] for i in ids} == {'Image', 'Plot', 'StateTransitions', 'RawMessages'}


def test_each_panel_config_uses_the_keys_of_the_sdk_layout_model(layout):
    """Compare with what foxglove.layouts (the SDK's typed layouts) writes for the same panel."""
    def sdk(panel) -> dict:
        return json.loads(panel.to_json())['config']

    for pid, config in layout['configById'].items():
        kind = pid.split('!')[0]
        if kind == 'Image':
            topic = config['imageMode']['imageTopic']
            want = sdk(fl.ImagePanel(config=fl.ImageConfig(
                image_mode=fl.ImageModeConfig(image_topic=topic))))
            assert want['imageMode'] == config['imageMode'], pid
        elif kind == 'Plot':
            want = sdk(fl.PlotPanel(config=fl.PlotConfig(
                paths=[fl.PlotSeries(value=p['value']) for p in config['paths']])))
            assert [p['value'] for p in want['paths']] == [p['value'] for p in config['paths']]
            assert set(want) <= set(config), pid
        elif kind == 'StateTransitions':
            want = sdk(fl.StateTransitionsPanel(config=fl.StateTransitionsConfig(
                paths=[fl.StateTransitionsSeries(value=p['value']) for p in config['paths']])))
            assert set(want) <= set(config), pid
        elif kind == 'RawMessages':
            want = sdk(fl.RawMessagesPanel(config=fl.RawMessagesConfig(
                topic_path=config['topicPath'])))
            assert want['topicPath'] == config['topicPath'], pid


def test_every_topic_and_field_the_layout_names_exists_in_the_graph(layout):
    topics = graph_topics()
    assert {'/camera/image_raw', '/tracker/observation', '/diagnostics'} <= set(topics), topics
    named = list(topic_paths(layout))
    assert {t for _, t, _ in named} == {'/tracker/debug_image', '/camera/image_raw',
                                        '/tracker/observation', '/prisms/joint_states',
                                        '/diagnostics'}
    for pid, topic, field in named:
        assert topic in topics, f'{pid}: no node publishes {topic}'
        if field:
            msg_fields = TYPES[topics[topic]].get_fields_and_field_types()
            name = field.split('[')[0]
            assert name in msg_fields, f'{pid}: {topics[topic]} has no field {name}'
            if '[' in field:
                assert msg_fields[name].startswith('sequence<'), f'{pid}: {field}'


def test_the_layout_is_installed_with_risley_bringup():
    installed = Path(get_package_share_directory('risley_bringup')) / 'config'
    assert (installed / 'foxglove_layout.json').read_text() == LAYOUT.read_text()
    assert LAYOUT.resolve().parent == (ROOT / 'risley_bringup' / 'config').resolve()
