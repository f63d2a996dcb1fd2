"""What imports what on the model side: prediction, the benchmark and the report use the shared run
helpers (rlrn_model/runs.py), never the training loop."""

import ast
from pathlib import Path

import rlrn_model

ROOT = Path(rlrn_model.__file__).parent


def _imports(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            out.add(("." * node.level) + (node.module or ""))
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
    return out


def test_predict_bench_and_report_do_not_import_train():
    for name in ("predict.py", "bench.py", "report.py", "tables.py", "evaluation.py", "runs.py"):
        imports = _imports(ROOT / name)
        assert ".train" not in imports and "rlrn_model.train" not in imports, name


CLOSED_LOOP = {"drive.py", "closed_loop.py", "bench.py", "cli.py", "dagger.py"}  # the loop of rlrn_data


def test_the_model_side_reads_only_the_reader_and_errors_of_rlrn_data():
    used = {i for p in ROOT.glob("*.py") if p.name not in CLOSED_LOOP for i in _imports(p) if i.startswith("rlrn_data")}
    assert used <= {"rlrn_data.reader", "rlrn_data.errors"}, used


def test_the_closed_loop_uses_the_loop_its_settings_and_the_reader():
    used = {i for name in CLOSED_LOOP for i in _imports(ROOT / name) if i.startswith("rlrn_data")}
    allowed = {"rlrn_data.reader", "rlrn_data.errors", "rlrn_data.loop", "rlrn_data.config", "rlrn_data.schema",
               "rlrn_data.geometry"}
    allowed |= {"rlrn_data.build", "rlrn_data.merge", "rlrn_data.drivers", "rlrn_data.validate"}  # DAgger records rollouts
    assert used <= allowed, used
