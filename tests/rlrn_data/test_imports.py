"""The direction of flow: nothing in rlrn_data imports rlrn_model."""

import ast
from pathlib import Path

import rlrn_data


def test_rlrn_data_never_imports_rlrn_model():
    root = Path(rlrn_data.__file__).parent
    offenders = []
    for path in sorted(root.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            offenders += [f"{path.name}: {n}" for n in names if n.split(".")[0] == "rlrn_model"]
    assert offenders == []
