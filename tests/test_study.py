"""The study runner and the results report at smoke size."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from mjx_hexapod import cli, study
from mjx_hexapod.config import override


def test_study_continues_runs_one_condition_and_reports(smoke_run, tmp_path):
    """CI size: the shared smoke run stands in for a finished ``default`` condition; ``share0`` runs (smaller)."""
    # control.mjx_impl "auto" (the study preset's) is resolved once for every condition: on this CPU the JAX
    # implementation, which share0's stored config names
    base = override(cli.preset_config("smoke"), {"experiment.generations": 2, "experiment.target_generations": 2,
                                                  "experiment.generalisation_terrains": 0,
                                                  "control.mjx_impl": "auto"})
    out = tmp_path / "study"
    shutil.copytree(smoke_run[0], out / "default")
    logs = []
    index = study.run_study(out, base, ["default", "share0"], "native", progress=False, log=logs.append)
    assert any(line.startswith("default: done already") for line in logs)
    assert any(line.startswith("control.mjx_impl auto: the JAX implementation") for line in logs)
    assert set(index["conditions"]) == {"default", "share0"} and index["conditions"]["share0"]["wall_s"] > 0
    share0 = json.loads((out / "share0" / "results.json").read_text())
    assert share0["config"]["transfer"]["n_transfer"] == 0 and share0["config"]["control"]["mjx_impl"] == "jax"
    # with nothing transferred the two conditions of a seed start from the same population: no jumpstart
    assert share0["metrics"]["jumpstart"]["per_seed"] == [0.0, 0.0]
    # nor at the end: the transfer runs are the scratch runs, so their validated best gaits and scores agree
    assert share0["validation"]["target_transfer"] == share0["validation"]["target_scratch"]
    assert share0["validation"]["difference"]["per_seed"] == [0.0, 0.0]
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
    assert row.endswith("| +0.50 (p 0.5) / - / - | +1.00 (p 0.5) / - / - | +0.00 (p 1) |"), row
    # a post-hoc look at validated gaits (fidelity.py --validate) fills the final gaits' and the validation's
    # columns; the initial gaits' column stays with the look that has them
    checked = {"backend": "native", "command": "python benchmarks/fidelity.py hand-made --validate",
               "fidelity": {"target_transfer": {"same_starts": rec([2.9, 3.1])},
                            "target_scratch": {"same_starts": rec([2.0, 2.0])}},
               "validation": dict(share0["validation"], difference=dict(share0["validation"]["difference"],
                                                                         mean=0.25, p_value=0.5))}
    (out / "share0" / "second_look_validated.json").write_text(json.dumps(checked))
    row = next(line for line in study.results_markdown(study.load_results([out])).splitlines()
               if line.startswith("| share0 |"))
    assert row.endswith("| +1.00 (p 0.5) / - / - | +1.00 (p 0.5) / - / - | +0.25 (p 0.5) |"), row
    (out / "share0" / "second_look_validated.json").unlink()
    # the report's data kept apart (docs/data/) makes the same report without the run folders
    kept = study.keep_report_data([out], tmp_path / "kept")
    assert kept == [tmp_path / "kept" / "study"]
    assert not list((tmp_path / "kept").rglob("checkpoints")) and (kept[0] / "share0" / "second_look_hand.json").exists()
    assert study.results_markdown(study.load_results(kept)) == text
    # copying again adds what is new and keeps what is there: the same files leave everything as it was; a
    # condition finished since is added with the grown study.json; a kept file that differs is refused
    before = {p: p.read_bytes() for p in kept[0].rglob("*") if p.is_file()}
    assert study.keep_report_data([out], tmp_path / "kept") == kept
    assert {p: p.read_bytes() for p in kept[0].rglob("*") if p.is_file()} == before
    shutil.copytree(out / "share0", out / "share5", ignore=shutil.ignore_patterns("checkpoints"))
    index = json.loads((out / "study.json").read_text())
    index["conditions"]["share5"] = dict(index["conditions"]["share0"], folder="share5")
    (out / "study.json").write_text(json.dumps(index))
    study.keep_report_data([out], tmp_path / "kept")
    assert (kept[0] / "share5" / "results.json").exists()
    assert json.loads((kept[0] / "study.json").read_text()) == index
    # a condition kept unfinished (its study.json entry only: an unfinished run has no report files) may
    # finish since: the index that carries it on replaces the kept one; one that rewrites its past is refused
    index["conditions"]["share20"] = {"folder": "share20", "overrides": {}, "finished": False, "wall_s": 5.0,
                                      "segments_s": [5.0]}
    (out / "study.json").write_text(json.dumps(index))
    study.keep_report_data([out], tmp_path / "kept")
    index["conditions"]["share20"].update(finished=True, wall_s=12.0, segments_s=[5.0, 7.0])
    (out / "study.json").write_text(json.dumps(index))
    study.keep_report_data([out], tmp_path / "kept")
    assert json.loads((kept[0] / "study.json").read_text()) == index
    rewritten = json.loads(json.dumps(index))
    rewritten["conditions"]["share20"]["segments_s"] = [4.0, 8.0]
    (out / "study.json").write_text(json.dumps(rewritten))
    with pytest.raises(FileExistsError, match="study.json"):  # share20 is kept finished: no entry may change
        study.keep_report_data([out], tmp_path / "kept")
    index["conditions"]["share20"].update(finished=False, wall_s=5.0, segments_s=[5.0])
    (kept[0] / "study.json").write_text(json.dumps(index))  # kept unfinished again, with its first segment
    with pytest.raises(FileExistsError, match="study.json"):  # a continuation whose first segment changed
        study.keep_report_data([out], tmp_path / "kept")
    del index["conditions"]["share20"]
    (kept[0] / "study.json").write_text(json.dumps(index))
    (out / "study.json").write_text(json.dumps(index))
    (out / "share0" / "second_look_hand.json").write_text(json.dumps(dict(look, command="changed")))
    with pytest.raises(FileExistsError, match="share0/second_look_hand.json .*refusing to overwrite"):
        study.keep_report_data([out], tmp_path / "kept")
    assert json.loads((kept[0] / "share0" / "second_look_hand.json").read_text()) == look
    del index["conditions"]["default"]  # an index that lost a condition is not a continuation: refused too
    (out / "study.json").write_text(json.dumps(index))
    (out / "share0" / "second_look_hand.json").write_text(json.dumps(look))
    with pytest.raises(FileExistsError, match="study.json"):
        study.keep_report_data([out], tmp_path / "kept")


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
    assert share0["config"]["transfer"]["n_transfer"] == 0 and share0["config"]["control"]["mjx_impl"] == "jax"
    # with nothing transferred the two conditions of a seed start from the same population: no jumpstart
    assert share0["metrics"]["jumpstart"]["per_seed"] == [0.0, 0.0]
    # nor at the end: the transfer runs are the scratch runs, so their validated best gaits and scores agree
    assert share0["validation"]["target_transfer"] == share0["validation"]["target_scratch"]
    assert share0["validation"]["difference"]["per_seed"] == [0.0, 0.0]
    assert index["conditions"]["share0"]["source_from"] == index["conditions"]["share0"]["scratch_from"] == "default"
    assert any(line.startswith("share0: ") and "the source task and the scratch runs of default" in line
               for line in logs)
    again = study.run_study(out, base, ["default"], "native", progress=False, log=logs.append)
    assert any("done already" in line for line in logs) and set(again["conditions"]) == {"default", "share0"}
    # the shared source task and scratch runs are those share0 would have evolved itself: the same results,
    # bit for bit
    fresh = study.run_study(tmp_path / "fresh", base, ["share0"], "native", progress=False, log=logs.append,
                            share_source=False)
    assert not {"source_from", "scratch_from"} & set(fresh["conditions"]["share0"])
    alone = json.loads((tmp_path / "fresh" / "share0" / "results.json").read_text())
    assert set(alone) == set(share0)
    for key in set(alone) - {"timings", "chunks"}:
        assert alone[key] == share0[key], key
    rows = lambda d: [r for r in map(json.loads, (d / "metrics.jsonl").read_text().splitlines())]
    strip = lambda rs: [{k: v for k, v in r.items() if k != "time"} for r in rs]
    assert strip(rows(tmp_path / "fresh" / "share0")) == strip(rows(out / "share0"))
    text = study.results_markdown(study.load_results([out]), tmp_path / "img")
    assert "| the paper says | we measure | holds here? |" in text and "## Ablations" in text
    assert "study/share0" in text and "Fig. 11: 3-posture individuals" in text
    assert len(list((tmp_path / "img").glob("*.png"))) == 4


@pytest.mark.parametrize("args,field", [
    (["--seeds", "3"], "experiment.seeds"),  # 6 source and 6 target runs split, the 3 shared scratch runs not
    (["--backend", "native"], "--backend mjx"),
    (["--resume", "runs/x"], "--resume"),
])
def test_a_study_over_processes_is_refused_before_any_process_waits(tmp_path, args, field):
    import os
    import subprocess
    import sys

    from conftest import ROOT, script_env

    out = tmp_path / "never"
    p = subprocess.run([sys.executable, os.path.join(ROOT, "experiments", "study.py"), "--preset", "smoke",
                        "--conditions", "default", "share5", "--out", str(out), "--coordinator-address",
                        "127.0.0.1:9", "--num-processes", "2", "--process-id", "1", *args],
                       capture_output=True, text=True, timeout=120, env=script_env(), cwd=ROOT)
    assert p.returncode == 2 and field in p.stderr, p.stderr[-2000:]
    assert "waiting" not in p.stderr and not out.exists() and not (tmp_path / "never-process1").exists()


def test_unknown_condition_is_refused():
    with pytest.raises(ValueError, match="condition"):
        study.condition_config(cli.preset_config("smoke"), "magic")


def test_every_condition_is_a_valid_config_that_changes_what_it_names():
    base = cli.preset_config("smoke")
    for name, fields in study.CONDITIONS.items():
        cfg = study.condition_config(base, name)  # config.validate range-checks every field
        for field, value in fields.items():
            section, key = field.split(".")
            assert getattr(getattr(cfg, section), key) == value, (name, field)
    physics = lambda c: (c.control.solver_iterations, c.control.ls_iterations, c.robot.max_torque,
                         c.control.matmul_precision)
    # the defaults' physics since 2026-12-22 is iter4_torque1.0's but for the matrix products' precision (float32
    # since 2026-12-23; the condition keeps JAX's default, as its runs had) and the line search (4 iterations
    # since 2026-12-24, the condition keeps its runs' 8); the physics conditions mean the same
    # whatever the defaults, so they read the same from a base with the physics before
    old = study.condition_config(base, "iter2_torque3.0")
    for b in (base, old):
        assert physics(study.condition_config(b, "iter2_torque3.0")) == (2, 6, 3.0, "default")
        assert physics(study.condition_config(b, "torque1.5")) == (2, 6, 1.5, "default")
        assert physics(study.condition_config(b, "iter4")) == (4, 8, 3.0, "default")
        assert physics(study.condition_config(b, "iter4_torque1.0")) == (4, 8, 1.0, "default")
        two = study.condition_config(b, "samples2")
        assert physics(two) == (4, 8, 1.0, "default") and two.fitness.samples == 2
    assert physics(base) == (4, 4, 1.0, "float32") and study.condition_config(base, "default") == base


def test_the_physics_conditions_give_the_physics_their_kept_study_runs_had():
    """A physics condition run again simulates what its run in the kept 20-seed study did: every field of
    ``robot``, ``control``, ``terrain`` and ``fitness`` as in that run's saved config (the study preset)."""
    import dataclasses

    from mjx_hexapod.store import RunStore

    kept = Path(__file__).resolve().parents[1] / "docs" / "data" / "gpu-study-full"
    from mjx_hexapod.task import resolve_mjx_impl

    base = resolve_mjx_impl(cli.preset_config("study"))  # on this CPU the JAX implementation, as the kept runs
    for name in ("torque1.5", "iter4_torque1.0", "samples2"):
        ran = dataclasses.asdict(RunStore.open(kept / name).config)
        now = dataclasses.asdict(study.condition_config(base, name))
        for section in ("robot", "control", "terrain", "fitness"):
            assert now[section] == ran[section], (name, section)


def test_the_report_names_mujoco_warp_where_a_run_simulated_on_it(smoke_run, tmp_path):
    results = study.load_results([smoke_run[0]])
    (label, res), = results.items()
    assert "(MuJoCo Warp)" not in study.results_markdown(results, tmp_path / "img")
    res = {**res, "backend": "mjx", "config": {**res["config"], "control": {**res["config"]["control"],
                                                                              "mjx_impl": "warp"}}}
    assert "backend mjx (MuJoCo Warp);" in study.results_markdown({label: res}, tmp_path / "img")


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


def _files(folder):
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_a_target_only_condition_takes_over_the_finished_source_task_read_only(smoke_run, tmp_path):
    """``share5`` differs from the smoke run only in ``transfer.n_transfer``: it starts from that run's final
    source states and history, bit for bit, and leaves the donor's files untouched; a condition whose source
    task differs is refused before anything is written, naming the field."""
    import jax
    import numpy as np

    from mjx_hexapod import pipeline
    from mjx_hexapod.config import source_differences
    from mjx_hexapod.store import RunFolderError, RunStore

    donor_dir = tmp_path / "study" / "default"
    shutil.copytree(smoke_run[0], donor_dir)
    before = _files(donor_dir)
    donor_cfg = RunStore.open(donor_dir).config
    cfg = study.condition_config(donor_cfg, "share5")
    assert source_differences(cfg, donor_cfg) == {}
    index = {"conditions": {"default": {"folder": "default", "finished": True}}}
    assert study.source_donor(tmp_path / "study", cfg, "native", index) == "default"
    assert study.source_donor(tmp_path / "study", cfg, "mjx", index) is None
    other = override(cfg, {"mgg.offspring": 6})
    assert study.source_donor(tmp_path / "study", other, "native", index) is None

    exp = pipeline.Experiment.create(tmp_path / "share5", cfg, "native", source_from=donor_dir, progress=False,
                                     log=lambda line: None)
    donor = pipeline.Experiment(RunStore.open(donor_dir), "native", progress=False, log=lambda line: None)
    _, tree = donor.store.restore_latest([donor._template(1)], set_aside=False)
    for k, v in tree["source"]["history"].items():
        np.testing.assert_array_equal(exp.history["source"][k], v, err_msg=k)
    for a, b in zip(jax.tree.leaves(exp.states["source"]), jax.tree.leaves(tree["source"]["state"])):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert exp.states["target"] is None and exp.features is None
    meta = json.loads((tmp_path / "share5" / "config.json").read_text())
    assert meta["source_from"]["folder"] == str(donor_dir.resolve())
    rows = [json.loads(line) for line in (tmp_path / "share5" / "metrics.jsonl").read_text().splitlines()]
    assert rows and all(r["task"] == "source" for r in rows)
    exp.store.wait()
    # resumed from its own first checkpoint, the run holds the donor's source and goes on with the target
    again = pipeline.Experiment.resume(tmp_path / "share5", progress=False, log=lambda line: None)
    assert int(np.asarray(again.states["source"].generation).max()) == cfg.experiment.generations
    assert _files(donor_dir) == before  # read only

    with pytest.raises(RunFolderError, match="mgg.offspring: 6 here vs 4 there"):
        pipeline.Experiment.create(tmp_path / "refused", other, "native", source_from=donor_dir)
    assert not (tmp_path / "refused").exists()


def test_a_transfer_only_condition_takes_over_the_scratch_runs_and_evolves_only_its_transfer_runs(smoke_run,
                                                                                                  tmp_path):
    """A run that takes over the smoke run's scratch runs (``scratch_from``) with the smoke run's own config
    evolves only the transfer half of the target task, interrupted and resumed on the way, and ends with
    that run's results and metrics rows bit for bit (native backend); the donor's files stay untouched;
    a config that differs outside ``config.TRANSFER_ONLY`` is refused before a folder is made."""
    import numpy as np

    from mjx_hexapod import pipeline
    from mjx_hexapod.config import scratch_differences
    from mjx_hexapod.store import RunFolderError, RunStore

    donor_dir = tmp_path / "donor"
    shutil.copytree(smoke_run[0], donor_dir)
    before = _files(donor_dir)
    cfg = RunStore.open(donor_dir).config
    assert scratch_differences(study.condition_config(cfg, "share5"), cfg) == {}
    assert "mgg.roulette" in scratch_differences(study.condition_config(cfg, "shifted"), cfg)

    quiet = dict(progress=False, log=lambda line: None)
    exp = pipeline.Experiment.create(tmp_path / "shared", cfg, "native", scratch_from=donor_dir, **quiet)
    assert exp.shared_scratch and exp._runs("target") == cfg.experiment.seeds
    exp._interrupt = True  # as after a Ctrl-C: the first chunk of the target task ends with a checkpoint
    with pytest.raises(pipeline.Interrupted, match="target generation"):
        exp.execute(handle_sigint=False)
    exp.store.close()
    part = pipeline.Experiment.resume(tmp_path / "shared", **quiet)
    assert np.asarray(part.states["target"].generation).shape == (cfg.experiment.seeds,)
    res = part.execute(handle_sigint=False)
    meta = json.loads((tmp_path / "shared" / "config.json").read_text())
    assert meta["scratch_from"]["folder"] == meta["source_from"]["folder"] == str(donor_dir.resolve())
    ref = json.loads((donor_dir / "results.json").read_text())
    assert set(res) == set(ref)
    for key in set(ref) - {"timings", "chunks"}:
        assert json.loads(json.dumps(res[key])) == ref[key], key
    rows = lambda d: [{k: v for k, v in r.items() if k != "time"}
                      for r in map(json.loads, (d / "metrics.jsonl").read_text().splitlines())]
    assert rows(tmp_path / "shared") == rows(donor_dir)
    assert _files(donor_dir) == before  # read only

    other = override(cfg, {"mgg.roulette": "shifted"})
    with pytest.raises(RunFolderError, match="mgg.roulette: 'shifted' here vs 'proportional' there"):
        pipeline.Experiment.create(tmp_path / "refused", other, "native", scratch_from=donor_dir)
    assert not (tmp_path / "refused").exists()


def test_update_report_splices_new_sections_into_an_existing_report_and_keeps_the_rest():
    """Hand-made reports: what is replaced, where new conditions, tables and figures go, what stays."""
    fig = lambda label, n: f"![results_{label}_fig{n}.png](img/results_{label}_fig{n}.png)"
    claims = study.CLAIMS_HEADER  # what makes a section a result section
    old = "\n".join([
        "# T", "", "old head", "",
        "## a/default", "", "A0", claims, "",
        "## a/x", "", "X0", claims, "",
        "## b/default", "", "B0", claims, "",
        "## Ablations (b)", "", "AB0", "",
        "## Figures", "", fig("a_default", 11), fig("a_default", 14), "", fig("b_default", 11), "",
        "![baselines_z.png](img/baselines_z.png)", "",
        "## Baselines at equal evaluations", "", "first baselines", "",
        "## Baselines at equal evaluations", "", "second baselines", "",
        "## Notes", "", "written by hand", ""])
    new = "\n".join([
        "# T", "", "new head", "",
        "## a/default", "", "A1", claims, "",
        "## a/y", "", "Y1", claims, "",
        "## Ablations", "", "AA1", "",
        "## Figures", "", fig("a_default", 11), "", fig("a_y", 11), fig("a_y", 14), ""])
    text = study.update_report(old, new)
    headings = [line[3:] for line in text.splitlines() if line.startswith("## ")]
    assert headings == ["a/default", "a/x", "a/y", "b/default", "Ablations (a)", "Ablations (b)", "Figures",
                        "Baselines at equal evaluations", "Baselines at equal evaluations", "Notes"]
    body = lambda h: study._sections(text)[1][headings.index(h)][1]
    assert "A1" in body("a/default") and "A0" not in text and "X0" in body("a/x") and "Y1" in body("a/y")
    assert body("Ablations (a)").startswith("## Ablations (a)\n\nAA1") and "AB0" in body("Ablations (b)")
    assert [line for line in body("Figures").splitlines() if line] == [
        "## Figures", fig("a_default", 11), fig("a_y", 11), fig("a_y", 14), fig("b_default", 11),
        "![baselines_z.png](img/baselines_z.png)"]
    assert "first baselines" in text and "second baselines" in text and text.index("first") < text.index("second")
    assert "written by hand" in body("Notes") and "old head" in text and "new head" not in text
    assert study.update_report(text, new) == text  # the same update again changes nothing
    assert "new head" in study.update_report(old, new, keep_head=False)
    # a study that the report does not hold yet leads, before the first result section
    other = new.replace("## a/default", "## c/default").replace("## a/y", "## c/y").replace("a_", "c_")
    headings = [line[3:] for line in study.update_report(old, other).splitlines() if line.startswith("## ")]
    assert headings[:5] == ["c/default", "c/y", "a/default", "a/x", "b/default"]
    assert headings.index("Ablations (c)") < headings.index("Ablations (b)")
    # a condition whose name begins with another's (a/x_y, a/x) keeps its own figures: updated again with
    # one figure of a/x_y, that one replaces both of its old ones
    more = new.replace("## a/y", "## a/x_y").replace("a_y_", "a_x_y_")
    again = study.update_report(study.update_report(old, more), more.replace(fig("a_x_y", 14), ""))
    figs = study._sections(again)[1][-4][1]
    assert figs.count(fig("a_x_y", 11)) == 1 and fig("a_x_y", 14) not in figs


def test_report_cli_updates_an_existing_report_and_refuses_what_it_cannot_do(smoke_run, tmp_path, capsys):
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("report_cli", Path(__file__).parents[1] / "experiments" / "report.py")
    report = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(report)
    doc = tmp_path / "docs" / "results.md"
    assert report.main([str(smoke_run[0]), "--update", "--out", str(doc)]) == 2
    assert "does not exist" in capsys.readouterr().err and not doc.exists()
    doc.parent.mkdir()
    doc.write_text("# Mine\n\nmy preamble\n\n## Notes\n\nwritten by hand\n")
    assert report.main([str(smoke_run[0]), "--update", "--out", str(doc), "--baselines", str(tmp_path)]) == 2
    assert "baselines" in capsys.readouterr().err and doc.read_text().endswith("written by hand\n")
    assert report.main([str(smoke_run[0]), "--update", "--out", str(doc)]) == 0
    text = doc.read_text()
    assert text.startswith("# Mine\n\nmy preamble\n\n## Notes\n\nwritten by hand\n\n## run\n")
    assert study.CLAIMS_HEADER in text and "![results_run_fig11.png](img/results_run_fig11.png)" in text
    assert (doc.parent / "img" / "results_run_fig11.png").exists()
    assert report.main([str(smoke_run[0]), "--update", "--out", str(doc)]) == 0 and doc.read_text() == text
    assert report.main([str(tmp_path / "no-run"), "--update", "--out", str(doc)]) == 2  # not a run folder
    assert "no-run: neither a run folder" in capsys.readouterr().err and doc.read_text() == text


@pytest.mark.slow  # MJX on this 2-core CPU, one core a process
@pytest.mark.timeout(1800)
def test_a_study_over_two_processes_equals_one_process(tmp_path):
    """``experiments/study.py`` over two processes (one CPU core each, ``--backend mjx``): ``default``, then
    ``share0`` taking over its source task and scratch runs from process 0's checkpoint; every condition's
    report and metrics rows equal a one-process study's; only process 0 writes study.json and reports; the
    same command again finds both conditions done in both processes; a study interrupted by a SIGINT to
    process 1 in ``default``'s target task stops in both and the same command continues it. Every device
    holds 2 runs or more (4 seeds): with one run a device, MJX's float results on this CPU part in the last
    bits from the one-process batch's (seen with 2 seeds), and the chaotic rollouts make that visible in
    the means."""
    import os
    import signal
    import sys

    from conftest import ROOT, Processes

    script = [sys.executable, os.path.join(ROOT, "experiments", "study.py"), "--preset", "smoke", "--backend",
              "mjx", "--no-progress", "--conditions", "default", "share0", "--seeds", "4", "--source-trials", "1",
              "--generations", "2", "--target-generations", "2", "--experiment.generalisation_terrains", "0"]
    logs = tmp_path / "logs"

    def study_run(tag, out, processes, interrupt=False):
        run = Processes(logs, tag, [*script, "--out", str(out)], processes)
        if interrupt:  # SIGINT to process 1 once default's source task is done: both stop in its target task
            run.wait_for_rows(out / "default" / "metrics.jsonl", 2)
            run.procs[1].send_signal(signal.SIGINT)
        res, rcs = run.finish(900)
        assert rcs == [130 if interrupt else 0] * processes, Processes.tails(res)
        return res

    study_run("one", tmp_path / "one", 1)
    stopped = study_run("stopped", tmp_path / "two", 2, interrupt=True)
    assert all("interrupted at target generation" in r[1] and "study interrupted" in r[1] for r in stopped)
    res = study_run("two", tmp_path / "two", 2)  # the same command: default continued, share0 new
    assert all("default: resuming" in r[0] for r in res), [r[0] for r in res]
    assert "share0: " in res[1][0] and "the source task and the scratch runs of default" in res[1][0]
    index = json.loads((tmp_path / "two" / "study.json").read_text())["conditions"]
    assert index["share0"]["scratch_from"] == "default" and index["share0"]["finished"]
    other = tmp_path / "two-process1"
    assert not (other / "study.json").exists() and not list(other.glob("*/results.json"))
    assert not list(other.glob("*/checkpoints"))
    strip = lambda d: [{k: v for k, v in json.loads(line).items() if k != "time"}
                       for line in (d / "metrics.jsonl").read_text().splitlines()]
    for name in ("default", "share0"):
        a, b = (json.loads((tmp_path / f / name / "results.json").read_text()) for f in ("one", "two"))
        for key in set(a) - {"timings", "chunks"}:
            assert a[key] == b[key], (name, key)
        assert strip(tmp_path / "one" / name) == strip(tmp_path / "two" / name) == strip(other / name)
    again = study_run("again", tmp_path / "two", 2)
    assert all(r[0].count("done already") == 2 for r in again), [r[0] for r in again]


def test_each_condition_is_compared_with_the_reference_seed_by_seed():
    """Hand-made results: a condition with its own source runs gets means, difference and scipy's exact p
    against `default`; one that took over `default`'s source runs reads "same runs"; a missing look reads -."""
    from scipy.stats import wilcoxon

    def res(src_last, fresh, validated_t, validated_s):
        best = [[0.0, x] for x in src_last]  # [seeds, generations]
        return {"source": {"best": best},
                "fidelity": {"source": {"fresh_starts": {"ga": src_last, "re": fresh}}} if fresh else None,
                "validation": {"target_transfer": {"fitness": validated_t},
                               "target_scratch": {"fitness": validated_s}}}

    ref_src, ref_fresh = [4.0, 4.5, 5.0, 4.2, 4.8, 4.1], [3.9, 4.4, 4.8, 4.1, 4.6, 4.0]
    own_src = [a + d for a, d in zip(ref_src, [0.3, -0.1, 0.25, 0.4, -0.05, 0.15])]  # no ties
    val_t, val_s = [3.0, 3.2, 3.1, 2.9, 3.3, 3.0], [3.1, 3.0, 3.2, 3.0, 3.1, 2.9]
    conds = {"default": res(ref_src, ref_fresh, val_t, val_s),
             "own": res(own_src, None, [v - d for v, d in zip(val_t, [0.1, 0.3, -0.2, 0.15, 0.05, 0.25])], val_s),
             "taken": res(ref_src, ref_fresh, val_t, val_s)}
    lines = study.against_reference_table(conds)
    rows = {ln.split(" | ")[0][2:]: ln.strip("| ").split(" | ")[1:] for ln in lines if ln.startswith("| ")}
    assert set(rows) == {"condition", "own", "taken"}  # the reference gets no row of its own
    assert rows["taken"] == ["same runs", "same runs", "-", "same runs", "same runs"]  # no converged look here
    src_cell, fresh_cell, conv_cell, vt_cell, vs_cell = rows["own"]
    p = wilcoxon(own_src, ref_src, method="exact").pvalue
    assert src_cell == f"{sum(own_src) / 6:.2f} vs {sum(ref_src) / 6:.2f}, +0.16 (p {p:.2g})"
    assert fresh_cell == "-" and conv_cell == "-" and vs_cell == "same runs"
    assert vt_cell.endswith(f"-0.11 (p {wilcoxon(conds['own']['validation']['target_transfer']['fitness'], val_t, method='exact').pvalue:.2g})")
    assert not any(ln.startswith("| condition, runs") for ln in lines)  # no final gaits re-simulated: no table

    # the final gaits re-simulated: a second table, one row per condition and group, condition - default
    final = lambda t, s: {"target_transfer": {"converged": {"ga": t, "re": t}},
                          "target_scratch": {"converged": {"ga": s, "re": s}}}
    conds["default"]["fidelity"].update(final(val_t, val_s))
    conds["own"]["fidelity"] = final(own_src, val_s)
    lines = study.against_reference_table(conds)
    head = next(i for i, ln in enumerate(lines) if ln.startswith("| condition, runs"))
    assert lines[head] == f"| condition, runs | {study.SECOND_LOOK['converged']} |"
    rows = dict(ln.strip("| ").split(" | ") for ln in lines[head + 2:] if ln.startswith("| "))
    p = wilcoxon(own_src, val_t, method="exact").pvalue
    assert rows == {"own, transfer": f"{(sum(own_src) - sum(val_t)) / 6:+.2f} (p {p:.2g})", "own, scratch": "same runs",
                    "taken, transfer": "-", "taken, scratch": "-"}


def test_a_condition_that_extends_another_is_listed_under_the_nearest_one(monkeypatch):
    """Hand-made conditions: ``c`` sets all of ``b``'s fields and more, ``b`` all of ``a``'s, ``d`` one of
    ``a``'s to another value: ``c`` goes under ``b`` (the nearest), ``b`` under ``a``, ``d`` nowhere; the
    reference, which every condition extends, is never a base; unknown names are left out."""
    monkeypatch.setattr(study, "CONDITIONS", {"default": {}, "a": {"x": 1}, "b": {"x": 1, "y": 2},
                                              "c": {"x": 1, "y": 2, "z": 3}, "d": {"x": 5, "y": 2}})
    assert study.nested_references(["default", "a", "b", "c", "d", "other"]) == {"a": ["b"], "b": ["c"]}
    assert study.nested_references(["default", "a", "c"]) == {"a": ["c"]}
    assert study.nested_references(["default", "c", "d"]) == {}
    monkeypatch.undo()
    assert study.nested_references(list(study.CONDITIONS)) == {"iter4_torque1.0": ["samples2"]}


def test_fig10_levels_off_only_when_its_last_tenth_adds_under_one_percent_of_the_rise():
    """Hand-made curves over 0..100 generations: a plateau levels off, a steady climb does not, a flat or
    falling curve does not rise; the tail is the last tenth of the generations."""
    g = np.arange(101)
    plateau = 1.0 + 3.0 * (1 - np.exp(-g / 10))  # the last ten generations add e^-9 - e^-10 of the rise
    assert study.fig10_shape(plateau)[:2] == (True, 10) and study.fig10_shape(plateau)[2] < 1e-3
    climb = 1.0 + 0.03 * g  # every generation adds the same: the last tenth adds 10%
    assert study.fig10_shape(climb) == (True, 10, pytest.approx(0.1))
    assert study.fig10_shape(np.full(101, 2.0)) == (False, 10, 0.0)
    assert study.fig10_shape(2.0 - 0.01 * g)[0] is False
    assert study.fig10_shape([1.0, 3.0]) == (True, 1, 1.0)  # one generation: the tail is it
    # either side of the 1% bar: a rise of 1.0 over 90 generations, then 0.009 or 0.0105 more over the last ten
    for extra, levelled in ((0.009, True), (0.0105, False)):
        curve = np.r_[np.linspace(1.0, 2.0, 91), 2.0 + np.linspace(0, extra, 11)[1:]]
        assert (study.fig10_shape(curve)[2] < study.LEVELLED) is levelled


def test_load_results_keeps_runs_of_one_name_apart_and_names_a_folder_that_is_not_a_run(tmp_path):
    """Two run folders called ``default`` (each the only condition of a study made with --out) are both
    reported, the second as ``parent/default``; a folder with its own results.json is a run even beside a
    study.json; a folder with neither is an error that names it, not an empty report."""
    for name, value in (("a", 1), ("b", 2)):
        (tmp_path / name / "default").mkdir(parents=True)
        (tmp_path / name / "default" / "results.json").write_text(json.dumps({"value": value}))
    got = study.load_results([tmp_path / "a" / "default", tmp_path / "b" / "default"])
    assert {k: v["value"] for k, v in got.items()} == {"default": 1, "b/default": 2}
    assert [label for label, _ in study.finished_runs(tmp_path / "a" / "default")] == ["default"]
    kept = tmp_path / "kept"  # a run's files kept flat beside its study.json, as in docs/data/cpu-fall-averse/
    kept.mkdir()
    (kept / "study.json").write_text(json.dumps({"conditions": {"default": {"folder": "default"}}}))
    (kept / "results.json").write_text(json.dumps({"value": 3}))
    assert not study.is_study(kept) and study.finished_runs(kept) == [("kept", kept)]
    assert study.load_results([kept])["kept"]["value"] == 3
    (tmp_path / "empty").mkdir()
    assert study.finished_runs(tmp_path / "empty") == []
    with pytest.raises(FileNotFoundError, match="empty"):
        study.load_results([tmp_path / "empty"])
