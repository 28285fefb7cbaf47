"""The layout a robot installs: no package but the simulator's needs the simulator.

A machine runs every package except excavator_sim (docs/ARCHITECTURE.md). This checks the two
ways a package could still need it: an import in its code, or a run-time dependency in its
package.xml. Tests (a package's test/ and tests/) and bench/ may use the simulator.
"""
import ast
from pathlib import Path
import xml.etree.ElementTree as ET

ROOT = Path(__file__).resolve().parent.parent
SRC = ROOT / 'ros2_ws' / 'src'
SIM = 'excavator_sim'
RUN_DEPENDS = ('depend', 'exec_depend', 'build_depend', 'build_export_depend')


def _imports(path: Path):
    tree = ast.parse(path.read_text(), str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            yield node.lineno, node.module


def test_no_package_code_but_the_sims_imports_the_sim():
    found = []
    for pkg in sorted(p for p in SRC.iterdir() if (p / 'package.xml').is_file()):
        if pkg.name == SIM:
            continue
        for path in sorted(pkg.rglob('*.py')):
            if 'test' in path.relative_to(pkg).parts[:1]:
                continue
            found += [f'{path.relative_to(ROOT)}:{line}: {name}' for line, name in
                      _imports(path) if name == SIM or name.startswith(SIM + '.')]
    assert not found, 'these import the simulator:\n' + '\n'.join(found)
    assert len(list(SRC.glob('*/package.xml'))) >= 8  # the walk saw the packages


def test_no_package_xml_but_tests_depends_on_the_sim():
    depends = {}
    for xml in sorted(SRC.glob('*/package.xml')):
        root = ET.parse(xml).getroot()
        name = root.findtext('name')
        depends[name] = {e.tag for e in root if e.text and e.text.strip() == SIM}
    assert SIM in depends
    bad = {n: sorted(tags & set(RUN_DEPENDS)) for n, tags in depends.items()
           if tags & set(RUN_DEPENDS)}
    assert not bad, f'run-time dependencies on {SIM}: {bad}'


def test_the_shared_helpers_do_not_import_the_sim_or_bags():
    for pkg in ('excavator_common',):
        for path in (SRC / pkg / pkg).glob('*.py'):
            names = [n for _, n in _imports(path)]
            assert not [n for n in names if n.startswith(('excavator_sim', 'excavator_bags'))]
