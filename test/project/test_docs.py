"""
The documentation: generated pages current, node endpoints as documented, every page found.

The reference tables of docs/ (node topics and parameters, command options) are written by
scripts/gen_docs.py; regenerating them must give the committed bytes.  The endpoints it
documents are a declaration (ENDPOINTS), checked here against what each node creates.  Every
page is linked from the README or the docs index, and every relative link resolves, anchors
included.
"""

import importlib.util
from pathlib import Path
import re
import sys

import cv2
import numpy as np
import pytest
from suite import ROOT

DOCS = ROOT / 'docs'
README = ROOT / 'README.md'


def load_generator():
    spec = importlib.util.spec_from_file_location('gen_docs', ROOT / 'scripts' / 'gen_docs.py')
    module = importlib.util.module_from_spec(spec)
    sys.modules['gen_docs'] = module  # (dataclasses look their module up there)
    spec.loader.exec_module(module)
    return module


gen_docs = load_generator()


# -- generated pages --------------------------------------------------------------------------
def test_generated_pages_are_what_the_generator_writes_from_the_specs():
    problems = gen_docs.stale_pages()
    assert not problems, (
        'docs/ is not current: ' + '; '.join(problems) + ' (run `python scripts/gen_docs.py`)'
    )


def test_a_changed_spec_makes_its_page_stale(monkeypatch):
    """Check the check: a new default of one tracker parameter changes the tracker page."""
    import dataclasses

    from risley_tracker_node import parameters

    page = DOCS / 'nodes' / 'tracker.md'
    before = gen_docs.render(page.read_text())
    specs = list(parameters.SPECS)
    i = next(i for i, s in enumerate(specs) if s.name == 'tracker.command_latency')
    specs[i] = dataclasses.replace(specs[i], default=0.006)
    monkeypatch.setattr(parameters, 'SPECS', tuple(specs))
    after = gen_docs.render(page.read_text())
    assert before == page.read_text() and after != before
    assert '| `tracker.command_latency` | double | `0.006` |' in after


def test_every_node_parameter_is_on_its_page():
    """Check the blocks name every spec of every node (not just that they are current)."""
    for node in gen_docs.NODES:
        page = (DOCS / 'nodes' / f'{node.removesuffix("_node")}.md').read_text()
        for spec in gen_docs.specs_of(node):
            assert f'| `{spec.name}` |' in page, f'{spec.name} of {node}'
    index = (DOCS / 'nodes' / 'index.md').read_text()
    for spec in gen_docs.geometry_specs():
        assert f'| `{spec.name}` |' in index, spec.name


# -- the documented endpoints are the nodes' ---------------------------------------------------
NAMESPACE = '/docs_check'
W, H = 64, 48
SMALL_CAMERA = {
    'camera.width': W,
    'camera.height': H,
    'camera.principal_point': [(W - 1) / 2, (H - 1) / 2],
}
VARIANTS = [
    ('sim', {}),
    ('sim', {'sim.simulate_motors': False, 'sim.publish_clock': True}),
    ('tracker', {}),
    ('tracker', {'tracker.camera_info': 'use'}),
    ('tracker', {'tracker.camera_info': 'ignore', 'tracker.debug_image': True}),
    ('motor', {'serial.port': '/nonexistent/risley-docs', 'autostart': False}),
    ('camera', {}),
]


def node_class(node):
    classes = {'sim': ('risley_sim_node.sim_node', 'SimNode'),
               'tracker': ('risley_tracker_node.tracker_node', 'TrackerNode'),
               'motor': ('risley_motor_node.motor_node', 'MotorNode'),
               'camera': ('risley_camera_node.camera_node', 'CameraNode')}
    module, name = classes[node]
    return getattr(importlib.import_module(module), name)


def endpoint_of(entity, direction):
    """Return (direction, resolved topic, type, QoS text) of a publisher or subscription."""
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    qos = entity.qos_profile
    reliability = {ReliabilityPolicy.RELIABLE: 'reliable',
                   ReliabilityPolicy.BEST_EFFORT: 'best effort'}[qos.reliability]
    durability = {DurabilityPolicy.VOLATILE: 'volatile',
                  DurabilityPolicy.TRANSIENT_LOCAL: 'transient local'}[qos.durability]
    cls = entity.msg_type
    kind = f'{cls.__module__.split(".")[0]}/msg/{cls.__name__}'
    return (direction, entity.topic_name, kind, f'{reliability}, {durability}, keep last '
            f'{qos.depth}')


@pytest.mark.graph
@pytest.mark.parametrize('node, overrides', VARIANTS, ids=lambda v: str(v))
def test_each_node_creates_the_endpoints_its_page_documents(node, overrides, tmp_path):
    import rclpy
    from rclpy.parameter import Parameter

    values = {**SMALL_CAMERA, **overrides}
    if node == 'camera':
        assert cv2.imwrite(str(tmp_path / 'frame0.png'), np.full((H, W), 40, np.uint8))
        values['camera.source'] = str(tmp_path)
    specs = {s.name: s.default for s in (*gen_docs.geometry_specs(), *gen_docs.specs_of(node))}
    declared = {**specs, **values}
    expected = {
        (e.direction,
         e.topic if e.topic.startswith('/') else f'{NAMESPACE}/{e.topic}',
         e.type, e.qos)
        for e in gen_docs.ENDPOINTS
        if e.node == node and e.exists(declared)
    }
    cls = node_class(node)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        instance = cls(
            context=ctx,
            namespace=NAMESPACE,
            parameter_overrides=[Parameter(k, value=v) for k, v in values.items()
                                 if k in specs],
            start_parameter_services=False,
            enable_rosout=False,
        )
        try:
            created = {endpoint_of(p, 'out') for p in instance.publishers} | {
                endpoint_of(s, 'in') for s in instance.subscriptions
            }
        finally:
            getattr(instance, 'close', lambda: None)()
            instance.destroy_node()
    finally:
        ctx.try_shutdown()
    created = {e for e in created if e[1] not in gen_docs.STANDARD_TOPICS}
    assert created == expected, (
        f'{node} with {overrides}: created but not in ENDPOINTS (scripts/gen_docs.py): '
        f'{sorted(created - expected)}; declared but not created: {sorted(expected - created)}'
    )


# -- every page found, every link resolves ------------------------------------------------------
LINK = re.compile(r'\[[^\]]*\]\(([^)\s]+)\)')
HEADING = re.compile(r'^#{1,6} +(.+?) *#*$', re.M)


def prose(text):
    """Return `text` without fenced code blocks and code spans (links there are not links)."""
    text = re.sub(r'^```.*?^```', '', text, flags=re.S | re.M)
    return re.sub(r'`[^`\n]*`', '', text)


def slug(heading, seen):
    """Return the anchor a code host gives a heading (GitHub's rule), unique in its page."""
    text = re.sub(r'`([^`]*)`', r'\1', heading)
    text = re.sub(r'\[([^\]]*)\]\([^)]*\)', r'\1', text)
    base = re.sub(r'[^\w\- ]', '', text.lower()).replace(' ', '-')
    n = seen.get(base, 0)
    seen[base] = n + 1
    return base if n == 0 else f'{base}-{n}'


def anchors(path):
    seen: dict[str, int] = {}
    text = re.sub(r'^```.*?^```', '', path.read_text(), flags=re.S | re.M)
    return {slug(h, seen) for h in HEADING.findall(text)}


def pages():
    return [README, ROOT / 'CONTRIBUTING.md', *sorted(DOCS.rglob('*.md'))]


def links(path):
    return [t for t in LINK.findall(prose(path.read_text()))
            if not re.match(r'[a-z]+:', t)]


def test_the_slug_rule_is_the_code_hosts():
    seen: dict[str, int] = {}
    assert slug("The simulated bench's error modes", seen) == 'the-simulated-benchs-error-modes'
    assert slug('`risley view`: Foxglove, 2.0', seen) == 'risley-view-foxglove-20'
    assert [slug('Topics', seen), slug('Topics', seen)] == ['topics', 'topics-1']


def test_every_relative_link_resolves_to_a_file_and_its_anchor():
    broken = []
    for page in pages():
        for target in links(page):
            file, _, anchor = target.partition('#')
            path = (page.parent / file).resolve() if file else page
            if not path.exists():
                broken.append(f'{page.relative_to(ROOT)}: {target} (no such file)')
            elif anchor and path.suffix == '.md' and anchor not in anchors(path):
                broken.append(f'{page.relative_to(ROOT)}: {target} (no such heading)')
    assert not broken, '\n'.join(broken)


def test_the_link_check_finds_a_broken_link(tmp_path):
    page = tmp_path / 'a.md'
    page.write_text('# A\n\n[ok](#a), [bad](#b), `[code](nowhere.md)`\n')
    assert links(page) == ['#a', '#b']
    assert anchors(page) == {'a'}


def test_every_docs_page_is_linked_from_the_readme_or_the_docs_index():
    index = DOCS / 'index.md'
    linked = {
        (page.parent / t.partition('#')[0]).resolve()
        for page in (README, index)
        for t in links(page)
        if t.partition('#')[0]
    }
    assert index.resolve() in linked, 'the README links docs/index.md'
    unlinked = [str(p.relative_to(ROOT)) for p in DOCS.rglob('*.md') if p.resolve() not in linked]
    assert not unlinked, f'pages neither the README nor docs/index.md links: {unlinked}'
    assert (ROOT / 'CONTRIBUTING.md').resolve() in linked


def test_the_readme_fits_a_landing_page_and_names_the_two_commands():
    text = README.read_text()
    assert len(text.splitlines()) <= 200
    assert ('./scripts/setup.sh && . ./env.sh && risley calibrate --sim && risley experiment '
            '--calibration output/calibration/calibrated.yaml') in text
    assert './scripts/test.sh' in text and './scripts/test.sh --quick' in text
    assert './scripts/test.sh' in (ROOT / '.ci' / 'run').read_text()


# -- licence and maintainers -------------------------------------------------------------------
def test_every_package_names_the_license_of_the_license_file_and_a_real_maintainer():
    import xml.etree.ElementTree as ET

    assert 'Apache License\n                           Version 2.0' in (
        ROOT / 'LICENSE').read_text()
    manifests = sorted(ROOT.glob('*/package.xml'))
    assert manifests
    for manifest in manifests:
        root = ET.parse(manifest).getroot()
        assert root.findtext('license') == 'Apache-2.0', manifest
        maintainer = root.find('maintainer')
        assert maintainer is not None and 'example.org' not in maintainer.get('email', ''), (
            manifest)


# -- citations in the code ----------------------------------------------------------------------
CITATION = re.compile(r'docs/([\w./-]+\.md)(?:#([\w-]+))?')
STALE_CITATION = re.compile(
    r'README,? ["\u201c]|README\'s \w+ (table|section|figures)|\b[Ii]ssue \d+'
)


def python_sources():
    """Return the project's .py files (not the venv, the build, the install)."""
    tops = [d for d in ROOT.iterdir()
            if d.is_dir() and not d.is_symlink() and d.name not in ('build', 'install', 'log')
            and not d.name.startswith('.')]
    return [p for top in tops for p in top.rglob('*.py')]


def test_every_docs_page_the_code_cites_exists_with_its_anchor():
    """Check the code and tests cite pages that exist, by path (docs/theory.md#calibration)."""
    cited, broken = 0, []
    for source in python_sources():
        for page, anchor in CITATION.findall(source.read_text()):
            cited += 1
            path = DOCS / page
            if not path.is_file():
                broken.append(f'{source.relative_to(ROOT)}: docs/{page} (no such page)')
            elif anchor and anchor not in anchors(path):
                broken.append(
                    f'{source.relative_to(ROOT)}: docs/{page}#{anchor} (no such heading)')
    assert cited > 10 and not broken, '\n'.join(broken) or f'only {cited} citations found'


def test_the_code_cites_no_readme_passage_and_no_issue_number():
    """Check no code or test cites a README section or an issue number: cite docs/ pages."""
    this = Path(__file__).resolve()
    found = [
        f'{path.relative_to(ROOT)}:{n}: {line.strip()}'
        for path in python_sources() if path.resolve() != this
        for n, line in enumerate(path.read_text().splitlines(), 1)
        if STALE_CITATION.search(line)
    ]
    assert not found, 'cite docs/<page>.md instead:\n' + '\n'.join(found)
