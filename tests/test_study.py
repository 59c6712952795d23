"""The study runner and the results report at smoke size."""

import json
import shutil

import pytest

from mjx_hexapod import cli, study
from mjx_hexapod.config import override


def test_study_continues_runs_one_condition_and_reports(smoke_run, tmp_path):
    """CI size: the shared smoke run stands in for a finished ``default`` condition; ``share0`` runs (smaller)."""
    base = override(cli.preset_config("smoke"), {"experiment.generations": 2, "experiment.target_generations": 2,
                                                  "experiment.generalisation_terrains": 0})
    out = tmp_path / "study"
    shutil.copytree(smoke_run[0], out / "default")
    logs = []
    index = study.run_study(out, base, ["default", "share0"], "native", progress=False, log=logs.append)
    assert any(line.startswith("default: done already") for line in logs)
    assert set(index["conditions"]) == {"default", "share0"} and index["conditions"]["share0"]["wall_s"] > 0
    share0 = json.loads((out / "share0" / "results.json").read_text())
    assert share0["config"]["transfer"]["n_transfer"] == 0
    # with nothing transferred the two conditions of a seed start from the same population: no jumpstart
    assert share0["metrics"]["jumpstart"]["per_seed"] == [0.0, 0.0]
    text = study.results_markdown(study.load_results([out]), tmp_path / "img")
    assert "| the paper says | we measure | holds here? |" in text and "## Ablations" in text
    assert "study/share0" in text and "Fig. 11: 3-posture individuals" in text
    assert len(list((tmp_path / "img").glob("*.png"))) == 4
    # a post-hoc look kept beside a run (benchmarks/fidelity.py --json RUN/second_look*.json) is reported with it,
    # and the ablation table takes its numbers: hand-made, transfer 0.5 better on the final, 1.0 on the initial gaits
    rec = lambda re: {"ga": [3.0, 3.0], "re": re}
    look = {"backend": "native", "command": "python benchmarks/fidelity.py hand-made",
            "fidelity": {g: {"same_starts": rec(re)} for g, re in
                         (("target_transfer", [2.5, 2.6]), ("target_scratch", [2.0, 2.1]),
                          ("initial_transfer", [2.0, 2.2]), ("initial_scratch", [1.0, 1.2]))}}
    (out / "share0" / "second_look_hand.json").write_text(json.dumps(look))
    text = study.results_markdown(study.load_results([out]))
    assert "Post-hoc second look `second_look_hand.json` (`python benchmarks/fidelity.py hand-made`" in text
    row = next(line for line in text.splitlines() if line.startswith("| share0 |"))
    assert row.endswith("| +0.50 (p 0.5) / - / - | +1.00 (p 0.5) / - / - |"), row


@pytest.mark.slow
def test_study_runs_conditions_resumes_and_reports(tmp_path):
    base = override(cli.preset_config("smoke"), {"experiment.source_trials": 1, "experiment.generations": 2,
                                                  "experiment.target_generations": 2,
                                                  "experiment.generalisation_terrains": 0})
    out = tmp_path / "study"
    logs = []
    index = study.run_study(out, base, ["default", "share0"], "native", progress=False, log=logs.append)
    assert set(index["conditions"]) == {"default", "share0"}
    share0 = json.loads((out / "share0" / "results.json").read_text())
    assert share0["config"]["transfer"]["n_transfer"] == 0
    # with nothing transferred the two conditions of a seed start from the same population: no jumpstart
    assert share0["metrics"]["jumpstart"]["per_seed"] == [0.0, 0.0]
    again = study.run_study(out, base, ["default"], "native", progress=False, log=logs.append)
    assert any("done already" in line for line in logs) and set(again["conditions"]) == {"default", "share0"}
    text = study.results_markdown(study.load_results([out]), tmp_path / "img")
    assert "| the paper says | we measure | holds here? |" in text and "## Ablations" in text
    assert "study/share0" in text and "Fig. 11: 3-posture individuals" in text
    assert len(list((tmp_path / "img").glob("*.png"))) == 4


def test_unknown_condition_is_refused():
    with pytest.raises(ValueError, match="condition"):
        study.condition_config(cli.preset_config("smoke"), "magic")


def test_second_look_compares_the_re_simulated_best_gaits_pairwise():
    """Hand-made fidelity records: transfer better by GA fitness, equal once re-simulated."""
    from scipy.stats import wilcoxon

    t_re = [2.0, 2.5, 3.0, 2.2, 2.9, 2.4]
    s_re = [a - d for a, d in zip(t_re, [-0.1, 0.12, -0.13, 0.21, -0.05, -0.07])]  # no ties: scipy's exact p
    rec = lambda ga, re: {"ga": ga, "re": re}
    res = {"fidelity": {"target_transfer": {"fresh_starts": rec([3.0] * 6, t_re)},
                        "target_scratch": {"fresh_starts": rec([2.5] * 6, s_re)}}}
    rows = study.second_look_rows(res)
    assert [r[0] for r in rows] == [study.SECOND_LOOK["fresh_starts"]]
    _, t, s, d = rows[0]
    assert t == pytest.approx(sum(t_re) / 6) and s == pytest.approx(sum(s_re) / 6)
    assert d["mean"] == pytest.approx((sum(t_re) - sum(s_re)) / 6)
    assert d["p_value"] == pytest.approx(wilcoxon(t_re, s_re, method="exact").pvalue)
    assert study.second_look_rows({"fidelity": None}) == []


def test_a_study_continued_over_several_calls_reports_the_whole_wall_time(tmp_path, monkeypatch):
    """An interrupted condition keeps the time it ran; the call that finishes it adds its own (hand-made
    executions in place of the pipeline: 0.2 s interrupted, then 0.1 s to the end)."""
    import time

    from mjx_hexapod import pipeline

    out = tmp_path / "study"
    (out / "default").mkdir(parents=True)
    (out / "default" / "config.json").write_text("{}")
    calls = []

    class Fake:
        def execute(self):
            calls.append(1)
            if len(calls) == 1:
                time.sleep(0.2)
                raise pipeline.Interrupted("interrupted")
            time.sleep(0.1)
            (out / "default" / "results.json").write_text(json.dumps({"timings": {"total_s": 0.1}}))

    monkeypatch.setattr(pipeline.Experiment, "resume", classmethod(lambda cls, *a, **k: Fake()))
    base = cli.preset_config("smoke")
    with pytest.raises(pipeline.Interrupted):
        study.run_study(out, base, ["default"], "native", progress=False, log=lambda s: None)
    first = json.loads((out / "study.json").read_text())["conditions"]["default"]
    assert not first["finished"] and len(first["segments_s"]) == 1 and first["segments_s"][0] >= 0.2
    assert study.load_results([out]) == {}  # an unfinished condition is not reported
    index = study.run_study(out, base, ["default"], "native", progress=False, log=lambda s: None)
    d = index["conditions"]["default"]
    assert d["finished"] and len(d["segments_s"]) == 2 and d["wall_s"] >= 0.3
    assert d["wall_s"] == pytest.approx(sum(d["segments_s"]), abs=1e-3)
