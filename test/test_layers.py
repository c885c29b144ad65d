"""The package's layers: every import runs downward (no circle), core/ needs only numpy and
pinocchio, and the nodes hold no input-pairing or fault policy of their own (core/ does)."""
import ast
import re
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / 'zmp_mm_control'

# lower rank = lower layer; a module may import only from a strictly lower rank
RANK = {
    'paths': 0, 'scheduling': 0, 'core': 1, 'sim': 2, 'ros': 2, 'view': 2, 'bag': 3, 'testing': 3,
    'analysis': 4, 'nodes': 5, 'launch': 5, 'graph': 6, 'cli': 7, '__init__': 8,
}
CORE_THIRD_PARTY = {'numpy', 'pinocchio'}


def _layer(path: Path) -> str:
    rel = path.relative_to(PACKAGE).parts
    return rel[0] if len(rel) > 1 else rel[0][:-3]


def _imports(path: Path) -> tuple[set[str], set[str]]:
    """(package layers, third-party top-level modules) one module imports."""
    rel = path.relative_to(PACKAGE).parts
    layers, outside = set(), set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = list(rel[:-1])[:len(rel) - node.level]
            parts = base + (node.module.split('.') if node.module else [])
            layers.add(parts[0] if parts else node.names[0].name)
        elif isinstance(node, ast.ImportFrom) and node.module:
            parts = node.module.split('.')
            if parts[0] == 'zmp_mm_control':
                layers.add(parts[1] if len(parts) > 1 else node.names[0].name)
            else:
                outside.add(parts[0])
        elif isinstance(node, ast.Import):
            for alias in node.names:
                parts = alias.name.split('.')
                if parts[0] == 'zmp_mm_control':
                    layers.add(parts[1])
                else:
                    outside.add(parts[0])
    return layers, outside


def test_every_import_runs_to_a_lower_layer():
    upward = []
    for path in sorted(PACKAGE.rglob('*.py')):
        own = _layer(path)
        assert own in RANK, f'{path}: layer {own!r} has no rank in this test'
        for target in _imports(path)[0] - {own}:
            assert target in RANK, f'{path} imports {target!r}, which has no rank'
            if RANK[target] >= RANK[own]:
                upward.append(f'{path.relative_to(PACKAGE)} ({own}) -> {target}')
    assert not upward, upward


def test_core_needs_only_numpy_and_pinocchio():
    for path in sorted((PACKAGE / 'core').rglob('*.py')):
        outside = _imports(path)[1] - set(sys.stdlib_module_names) - {'__future__'}
        assert outside <= CORE_THIRD_PARTY, (path.name, outside - CORE_THIRD_PARTY)


def test_nodes_leave_pairing_and_fault_policy_to_core():
    policy = re.compile(r'^\s*(def|class) \w*(pair|Pair|sync|Sync|latch|Latch|ramp|Ramp)\w*',
                        re.MULTILINE)
    found = {p.name: policy.findall(p.read_text()) for p in (PACKAGE / 'nodes').glob('*.py')}
    assert not {k: v for k, v in found.items() if v}, found
    controller = (PACKAGE / 'nodes' / 'controller.py').read_text()
    observer = (PACKAGE / 'nodes' / 'zmp_observer.py').read_text()
    assert 'core.input_sync import' in controller and 'core.supervisor import' in controller
    assert 'core.input_sync import' in observer
