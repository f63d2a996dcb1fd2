"""rlrn_model/demo.py: the stages of make demo and make reproduce, and how a failed stage ends."""

from __future__ import annotations


from rlrn_model import demo


def _args(*argv):
    import argparse

    ns = argparse.Namespace(data_preset="default", data=None, train_preset="quick", models=list(demo.DEMO_MODELS),
                            seeds=1, runs="runs", reports="reports")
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
    assert "[1/8] build the default dataset" in err and "[2/8] validate data/default" in err
    assert "stage 2 (validate data/default) failed with exit code 3; run the same command again to resume" in err
    assert demo._clock(3725) == "1:02:05" and demo._clock(65) == "1:05"
