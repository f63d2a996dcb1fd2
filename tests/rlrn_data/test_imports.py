"""The direction of flow: nothing in rlrn_data imports rlrn_model."""

import ast
from pathlib import Path

import rlrn_data


def test_rlrn_data_never_imports_rlrn_model():
    root = Path(rlrn_data.__file__).parent
    offenders = []
    for path in sorted(root.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            offenders += [f"{path.name}: {n}" for n in names if n.split(".")[0] == "rlrn_model"]
    assert offenders == []


def test_only_the_simulation_calls_libsumo():
    """Simulation is the simulator's one door: no other module imports libsumo or reaches through
    ``Simulation.ls``."""
    root = Path(rlrn_data.__file__).parent
    offenders = []
    for path in sorted(root.rglob("*.py")):
        if path.name == "sim.py":
            continue
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                names = [a.name for a in node.names] + ([node.module] if isinstance(node, ast.ImportFrom) and node.module else [])
                offenders += [f"{path.name}: import {n}" for n in names if n and n.split(".")[0] == "libsumo"]
            if isinstance(node, ast.Attribute) and node.attr == "ls":
                offenders.append(f"{path.name}:{node.lineno}: .ls")
    assert offenders == []


def test_rlrn_data_never_imports_torch(tiny_dataset, tmp_path):
    """A data-only install has no torch: every rlrn-data command must run with torch unimportable."""
    import subprocess
    import sys

    script = ("import sys; sys.modules['torch'] = None\n"  # `import torch` now raises ImportError
              "from rlrn_data.cli import main\n"
              f"assert main(['build', '--preset', 'tiny', '--out', {str(tmp_path / 'd')!r}, '-q']) == 0\n"
              f"assert main(['validate', {str(tiny_dataset)!r}]) == 0\n"
              f"assert main(['info', {str(tiny_dataset)!r}]) == 0\n"
              f"assert main(['show', {str(tiny_dataset)!r}, '--out', {str(tmp_path / 's.png')!r}]) == 0\n"
              "import rlrn_data.reader, rlrn_data.hub\n"
              "assert rlrn_data.reader.open_dataset(" + repr(str(tiny_dataset)) + ").load('train').gather([0])\n")
    p = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
