"""rlrn_model/demo.py: the stages of make demo and make reproduce, and how a failed stage ends."""

from __future__ import annotations


from rlrn_model import demo


def _args(*argv):
    import argparse

    ns = argparse.Namespace(data_preset="default", data=None, train_preset="quick", models=list(demo.DEMO_MODELS),
                            seeds=1, runs="runs", reports="reports", distances=[])
    for k, v in zip(argv[::2], argv[1::2]):
        setattr(ns, k, v)
    return ns


def test_demo_stages():
    plan = demo.stages(_args())
    assert [k for k, _, _ in plan] == ["build", "validate", *demo.DEMO_MODELS, "report"]
    build = plan[0][2]
    assert build[1:] == ["build", "--preset", "default", "--out", "data/default"]
    fit = plan[3][2]
    assert fit[1:] == ["fit", "--model", "baseline", "--data", "data/default", "--preset", "quick", "--seed", "0",
                       "--resume", "--out", "runs"]  # --resume: a re-run continues instead of starting over
    assert plan[-1][2][1:] == ["report", "--data", "data/default", "--runs", "runs", "--out", "reports"]


def test_the_quick_demo_also_trains_rlrn_t_at_the_papers_d(monkeypatch):
    """The quick preset's D is not the paper's 10 m: the demo trains rlrn-t at 10 m too, for the report's D sweep;
    the paper preset (D = 10 m) needs no extra run."""
    plans = []
    monkeypatch.setattr(demo, "stages", lambda args: plans.append(args.distances) or [])
    assert demo.main([]) == 0 and demo.main(["--train-preset", "paper"]) == 0
    assert plans == [[10.0], []]


def test_a_d_sweep_stage_names_its_run_and_d():
    plan = demo.stages(_args("distances", [10.0]))
    assert [k for k, _, _ in plan][-2:] == ["rlrn-t", "report"]
    cmd = plan[-2][2]
    assert cmd[cmd.index("--run-id") + 1] == "quick-D10"
    assert "model.confidence_range=10" in cmd and "model.relation_range=10" in cmd


def test_reproduce_stages():
    plan = demo.stages(_args("data_preset", "paper", "train_preset", "paper", "models", ["all"], "seeds", 3))
    fits = [cmd for k, _, cmd in plan if k in demo.ALL_MODELS]
    assert len(fits) == 3 * len(demo.ALL_MODELS) and {c[c.index("--seed") + 1] for c in fits} == {"0", "1", "2"}


def test_a_failed_stage_stops_the_demo(monkeypatch, capsys):
    calls = []

    class Done:
        def __init__(self, code):
            self.returncode = code

    monkeypatch.setattr(demo.subprocess, "run", lambda cmd: (calls.append(cmd), Done(0 if len(calls) < 2 else 3))[1])
    assert demo.main([]) == 3 and len(calls) == 2
    err = capsys.readouterr().err
    assert "[1/9] build the default dataset" in err and "[2/9] validate data/default" in err  # 5 models, rlrn-t D=10
    assert "stage 2 (validate data/default) failed with exit code 3; run the same command again to resume" in err
    assert demo._clock(3725) == "1:02:05" and demo._clock(65) == "1:05"
