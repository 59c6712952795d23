"""The experiment script end to end at the smoke preset: outputs, bad input, kill / resume."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import SMOKE, Processes
from conftest import script_env as env

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "experiments" / "transfer.py"
BASE = SMOKE


def cmd(*args):
    return [sys.executable, str(SCRIPT), *args]


def run(*args, timeout=300, full_opt=False):
    return subprocess.run(cmd(*args), capture_output=True, text=True, timeout=timeout, env=env(full_opt), cwd=ROOT)


@pytest.fixture(scope="session")
def reference(smoke_run):
    return smoke_run


def comparable(out: Path) -> dict:
    r = json.loads((out / "results.json").read_text())
    return {"source": r["source"], "target": r["target"], "metrics": r["metrics"],
            "best_gaits": r["best_gaits"], "generalisation": r["generalisation"], "evaluations": r["evaluations"]}


def test_smoke_run_writes_everything(reference):
    out, p = reference
    for name in ("config.json", "metrics.jsonl", "results.json", "phases.md", "fig10_source_fitness.png",
                 "fig11_posture_counts.png", "fig12_foot_paths.png", "fig13_motion_vectors.png",
                 "fig14_target_transfer.png"):
        assert (out / name).exists(), name
    r = json.loads((out / "results.json").read_text())
    seeds, gens = 2, 4
    assert np.shape(r["source"]["best"]) == (seeds, gens + 1)
    assert np.shape(r["target"]["transfer"]["best"]) == (seeds, gens + 1)
    assert np.shape(r["target"]["scratch"]["mean"]) == (seeds, gens + 1)
    assert r["evaluations"][0] == 20 and np.all(np.diff(r["evaluations"]) == 4 + 2)  # smoke: 4 children, 2 parents
    for k in ("jumpstart", "time_to_threshold", "asymptotic", "area_ratio"):
        m = r["metrics"][k]
        assert len(m["per_seed"]) == seeds and len(m["ci95"]) == 2 and m["p_value"] >= m["min_p"] in (0.5, 1.0)
    assert "threshold" in r["metrics"]
    assert np.shape(r["generalisation"]["transfer"]) == (seeds, 1)
    # parents are re-evaluated (mgg.reevaluate): a best may fall when its lucky draw is not repeated, but the
    # curves are the populations' best, finite and above the failure value
    for curve in r["target"]["transfer"]["best"] + r["target"]["scratch"]["best"]:
        assert np.all(np.isfinite(curve)) and min(curve) > r["config"]["fitness"]["worst"]
    meta = json.loads((out / "config.json").read_text())
    assert meta["backend"] == "native" and meta["versions"]["mujoco"] and "experiment" in meta["config"]
    rows = [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines()]
    assert [(x["task"], x["generation"]) for x in rows] == [("source", g) for g in (0, 2, 4)] + [
        ("target", g) for g in (0, 2, 4)]
    assert "jumpstart" in p.stdout and "verdict" in p.stdout and "cannot be significant" in p.stdout
    assert "Leg1" in (out / "phases.md").read_text()
    assert set(rows[0]["failed"]) == {"diverged", "launched", "fallen", "left_area"}
    assert "failures" in r["source"] and "by_cause" in r["source"]["failures"]
    assert r["metrics"]["jumpstart"]["min_p"] == 0.5 and "p_holm" in r["metrics"]["asymptotic"]
    assert "total_cost" in r["metrics"] and "effect_size" in r["metrics"]["area_ratio"]


def test_help_lists_every_field_with_its_meaning():
    p = run("--help")
    assert p.returncode == 0
    for opt in ("--mgg.insertion_rate", "--robot.kp", "--terrain.block_height", "--seeds", "--families", "--resume"):
        assert opt in p.stdout
    assert "position-servo gain [N m/rad]" in p.stdout and "study" in p.stdout and "experiment.seeds = 20" in p.stdout
    assert "(paper preset)" not in p.stdout
    src = subprocess.run([sys.executable, str(ROOT / "experiments" / "source.py"), "--help"], capture_output=True,
                         text=True, timeout=120, env=env(), cwd=ROOT)
    assert src.returncode == 0 and "--mgg.insertion_rate" in src.stdout
    assert "--terrain.block_height" not in src.stdout and "--transfer.n_transfer" not in src.stdout
    for noise in ("Failed to import warp", "os.fork()"):
        assert noise not in p.stdout + p.stderr + src.stdout + src.stderr


@pytest.mark.parametrize("args,field", [
    (["--seeds", "0"], "experiment.seeds"),
    (["--mgg.insertion_rate", "1.5"], "mgg.insertion_rate"),
    (["--families", "11"], "mgg.families"),
    (["--mgg.min_postures", "5", "--mgg.max_postures", "4"], "min_postures"),
    (["--backend", "gpu"], "experiment.backend"),
    (["--preset", "huge"], "preset"),
    (["--mgg.offspring", "0"], "mgg.offspring"),
    (["--generations", "ten"], "experiment.generations"),
    (["--num-processes", "0"], "--num-processes"),
    (["--process-id", "1"], "--num-processes"),
    (["--num-processes", "2"], "--coordinator-address"),
    (["--num-processes", "2", "--process-id", "2", "--coordinator-address", "127.0.0.1:1"], "--process-id"),
    (["--num-processes", "2", "--coordinator-address", "127.0.0.1:1", "--backend", "native"], "--backend mjx"),
    (["--num-processes", "3", "--coordinator-address", "127.0.0.1:1", "--backend", "mjx"], "experiment.seeds"),
])
def test_bad_input_is_refused_before_work(tmp_path, args, field):
    out = tmp_path / "never"
    p = run(*BASE, "--out", str(out), *args, timeout=120)
    assert p.returncode == 2
    assert field in p.stderr
    assert not out.exists()


def test_existing_out_is_not_overwritten_and_errors_say_what_is_there(reference, tmp_path):
    out = tmp_path / "taken"
    out.mkdir()
    (out / "precious.txt").write_text("keep me")
    p = run(*BASE, "--out", str(out), timeout=120)
    assert p.returncode == 2 and "refusing to overwrite" in p.stderr
    assert "precious.txt" in p.stderr and "not a run folder" in p.stderr and "--resume" not in p.stderr
    assert (out / "precious.txt").read_text() == "keep me" and len(list(out.iterdir())) == 1
    p = run(*BASE, "--out", str(reference[0]), timeout=120)  # a run folder: continue it instead
    assert p.returncode == 2 and f"--resume {reference[0]}" in p.stderr
    p = run("--resume", str(tmp_path / "nowhere"), timeout=120)
    assert p.returncode == 2 and "no such folder" in p.stderr
    p = run("--resume", str(out), timeout=120)
    assert p.returncode == 2 and "not a run folder" in p.stderr and "precious.txt" in p.stderr


def _wait_for(pred, proc, limit=240):
    t0 = time.time()
    while time.time() - t0 < limit:
        if pred():
            return True
        if proc.poll() is not None:
            return False
        time.sleep(0.01)
    return False


def _rows(out):
    try:
        return [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines() if x.strip()]
    except (OSError, json.JSONDecodeError):
        return []


def _saving(out):
    d = out / "checkpoints"
    return d.exists() and any("tmp" in p.name for p in d.iterdir())


KILL_POINTS = {
    "during_first_block": lambda out: any(r["task"] == "source" for r in _rows(out)),
    "during_a_save": _saving,
    "between_tasks": lambda out: any(r["task"] == "source" and r["generation"] == 4 for r in _rows(out)),
}


@pytest.mark.slow  # about a minute each on 2 cores; in CI, SIGINT + resume and the corrupt checkpoint stand in
@pytest.mark.parametrize("point", list(KILL_POINTS))
def test_sigkill_then_resume_is_bit_identical(reference, tmp_path, point):
    out = tmp_path / "run"
    proc = subprocess.Popen(cmd(*BASE, "--out", str(out)), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env=env(), cwd=ROOT)
    hit = _wait_for(lambda: KILL_POINTS[point](out), proc)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    assert hit, f"the run ended before reaching {point}"
    p = run("--resume", str(out), "--no-progress")
    assert p.returncode == 0, p.stderr[-3000:]
    assert comparable(out) == comparable(reference[0])
    rows = [(r["task"], r["generation"]) for r in _rows(out)]
    assert len(rows) == len(set(rows)) == 6  # no row twice after the resume


def test_sigint_saves_and_says_how_to_resume(reference, tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen(cmd(*BASE, "--out", str(out)), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env(), cwd=ROOT)
    assert _wait_for(lambda: any(r["task"] == "source" for r in _rows(out)), proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=240)
    assert proc.returncode == 130
    assert "SIGINT: finishing the current chunk" in err  # said at once, before the chunk ends
    assert f"--resume {out}" in err
    assert any(p.name.isdigit() for p in (out / "checkpoints").iterdir())
    # resuming from a mid-run checkpoint and getting the same numbers: test_corrupt_latest_checkpoint_falls_back
    # (and, slow, the SIGKILL points)


def test_a_sigint_during_the_final_evaluation_stops_cleanly_without_a_report(reference, tmp_path, monkeypatch):
    """A SIGINT that comes after the last generation (the study's timeout on the GPU did, during the fidelity
    check) gives the resumable Interrupted, not a traceback, and writes no results.json: a resume then redoes
    the evaluation and the report only (as test_corrupt_latest_checkpoint_falls_back's resume does)."""
    from mjx_hexapod import evaluation, pipeline

    out = tmp_path / "run"
    shutil.copytree(reference[0], out)
    (out / "results.json").unlink()
    checkpoints = sorted(p.name for p in (out / "checkpoints").iterdir())

    def interrupted(exp, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(evaluation, "evaluate_run", interrupted)
    exp = pipeline.Experiment.resume(out, progress=False, log=lambda *a: None)
    with pytest.raises(pipeline.Interrupted, match="final evaluation") as err:
        exp.execute(handle_sigint=False)
    assert f"--resume {out}" in str(err.value)
    assert not (out / "results.json").exists()
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == checkpoints  # nothing ran, nothing lost


def test_a_run_stopped_during_its_evaluation_redoes_only_the_parts_it_had_not_finished(reference, tmp_path,
                                                                                      monkeypatch):
    """The evaluation's finished parts are kept in evaluation/ until results.json is written: stopped in the
    unseen terrains, the resume reads the validation back instead of running it, and the results are those of
    a run never stopped."""
    from mjx_hexapod import evaluation, pipeline

    out = tmp_path / "run"
    shutil.copytree(reference[0], out)
    (out / "results.json").unlink()
    unseen = evaluation.generalisation

    def stopped(*args, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(evaluation, "generalisation", stopped)
    exp = pipeline.Experiment.resume(out, progress=False, log=lambda *a: None)
    with pytest.raises(pipeline.Interrupted, match="the evaluation's finished parts"):
        exp.execute(handle_sigint=False)
    assert sorted(p.name for p in (out / "evaluation").iterdir()) == ["validation.pkl"]
    assert not (out / "results.json").exists()

    def validated_again(*args, **kw):
        raise AssertionError("the kept validation was run again")

    monkeypatch.setattr(evaluation, "generalisation", unseen)
    monkeypatch.setattr(evaluation, "validate", validated_again)
    results = pipeline.Experiment.resume(out, progress=False, log=lambda *a: None).execute(handle_sigint=False)
    assert comparable(out) == comparable(reference[0])
    assert results["timings"]["evaluation_kept"] == ["validation"] and "validation_s" in results["timings"]
    assert results["validation"] == json.loads((reference[0] / "results.json").read_text())["validation"]
    assert not (out / "evaluation").exists()  # in results.json now


def test_a_kept_evaluation_part_is_used_only_for_the_same_run(tmp_path):
    from mjx_hexapod.evaluation import kept_part

    calls = []

    def compute():
        calls.append(1)
        return {"gaits": ("target", np.arange(3.0)), "n": len(calls)}

    first = kept_part(tmp_path, "part", "run-a", compute)
    assert kept_part(tmp_path, "part", "run-a", compute)["n"] == first["n"] == 1 and len(calls) == 1
    assert kept_part(tmp_path, "part", "run-b", compute)["n"] == 2  # another run state: computed again
    (tmp_path / "part.pkl").write_bytes(b"not a pickle")
    assert kept_part(tmp_path, "part", "run-b", compute)["n"] == 3  # unreadable: computed again, not an error
    assert kept_part(None, "part", "run-b", compute)["n"] == 4 and sorted(p.name for p in tmp_path.iterdir()) == [
        "part.pkl"]


def test_corrupt_latest_checkpoint_falls_back(reference, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(reference[0], out)
    steps = sorted(int(p.name) for p in (out / "checkpoints").iterdir() if p.name.isdigit())
    latest = out / "checkpoints" / str(steps[-1])
    for f in latest.rglob("*"):
        if f.is_file() and f.stat().st_size > 0 and "METADATA" not in f.name and "commit" not in f.name:
            f.write_bytes(b"garbage")
    p = run("--resume", str(out), "--no-progress")
    assert p.returncode == 0, p.stderr[-3000:]
    assert "falling back" in p.stdout + p.stderr
    assert comparable(out) == comparable(reference[0])


def test_resume_refuses_other_versions_and_configs(reference, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(reference[0], out)
    p = run("--resume", str(out), "--mgg.population", "30", "--no-progress", timeout=120)
    assert p.returncode == 2 and "mgg.population" in p.stderr
    meta = json.loads((out / "config.json").read_text())
    meta["versions"]["mujoco"] = "0.0.1"
    (out / "config.json").write_text(json.dumps(meta))
    p = run("--resume", str(out), "--no-progress", timeout=120)
    assert p.returncode == 2 and "mujoco" in p.stderr and "--allow-version-change" in p.stderr


LEGACY = ["--fitness.samples", "1", "--mgg.reevaluate", "false", "--mgg.roulette", "shifted", "--fitness.launch_margin", "100", "--fitness.launch_speed", "10000",
          "--fitness.max_speed", "0.35", "--transfer.knowledge", "harmonic", "--control.solver_iterations", "1",
          "--control.ls_iterations", "4", "--robot.contact_solref", "[0.01, 1]", "--robot.max_torque", "3.0", "--terrain.block_height",
          "[0.01, 0.025]", "--experiment.generalisation_terrains", "0"]


def test_legacy_smoke_run_is_bit_identical(tmp_path):
    """The refactor (MGG strategy, HexapodTask, pipeline) changed no number: version 0.1's smoke run, with its
    settings, gives the stored curves bit for bit (tests/data/legacy_smoke.json, from commit 6e00dc5). At XLA's
    default optimisations, as a user's run (the rest of the suite compiles with them off: conftest.py)."""
    want = json.loads((ROOT / "tests" / "data" / "legacy_smoke.json").read_text())
    out = tmp_path / "legacy"
    p = run(*BASE, "--out", str(out), *LEGACY, full_opt=True)
    assert p.returncode == 0, p.stderr[-3000:]
    r = json.loads((out / "results.json").read_text())
    assert r["evaluations"] == want["evaluations"]
    for k in ("best", "mean", "trials_best", "posture_counts"):
        assert r["source"][k] == want["source"][k], k
    for c in ("transfer", "scratch"):
        for k in ("best", "mean"):
            assert r["target"][c][k] == want["target"][c][k], (c, k)


def test_no_recompilation_after_the_first_chunk(tmp_path):
    """Every chunk after the first reuses the compiled program (one executable per chunk length)."""
    from mjx_hexapod import cli, pipeline
    from mjx_hexapod.config import override

    cfg = override(cli.preset_config("smoke"), {"experiment.generations": 8, "experiment.target_generations": 2,
                                                 "experiment.generalisation_terrains": 0})
    exp = pipeline.Experiment.create(tmp_path / "run", cfg, "native", progress=False, log=lambda *a: None,
                                     tasks=("source",))
    exp._run_task("source", pipeline._Progress(8, False, cfg), 0)
    assert len(exp.chunk_log) == 4 and list(exp._chunks) == [2]
    assert exp._chunks[2]._cache_size() == 1


def test_accumulated_fitness_is_checkpointed_and_restored(tmp_path):
    """``mgg.accumulate``: a run's checkpoint keeps each individual's evaluation count beside its fitness, and
    a resumed run reads both back (a run without it keeps the checkpoints it always had: tests/test_mgg.py)."""
    from mjx_hexapod import cli, pipeline
    from mjx_hexapod.config import override
    from mjx_hexapod.mgg import AccumulatedMGGState
    from mjx_hexapod.store import RunStore

    cfg = override(cli.preset_config("smoke"), {"experiment.generations": 2, "mgg.families": 2,
                                                 "mgg.accumulate": True, "experiment.generalisation_terrains": 0})
    exp = pipeline.Experiment.create(tmp_path / "run", cfg, "native", progress=False, log=lambda *a: None,
                                     tasks=("source",))
    exp._run_task("source", pipeline._Progress(2, False, cfg), 0)
    exp.store.wait()
    mgg = exp.states["source"].mgg
    assert isinstance(mgg, AccumulatedMGGState) and int(np.asarray(mgg.counts).max()) >= 2  # a parent survived
    again = pipeline.Experiment(RunStore.open(tmp_path / "run"), "native", progress=False, log=lambda *a: None)
    again.restore()
    back = again.states["source"].mgg
    np.testing.assert_array_equal(np.asarray(back.counts), np.asarray(mgg.counts))
    np.testing.assert_array_equal(np.asarray(back.fitness), np.asarray(mgg.fitness))


def test_a_sigint_after_the_shared_stop_check_stops_at_the_next_chunk(tmp_path, monkeypatch):
    """The processes decide to stop on the flag they share after a chunk (``parallel.any_process``); a SIGINT
    that sets this process's flag just after that check (while the metrics row and the checkpoint are
    written) must not stop this process alone: the run goes on to the next chunk and stops there, where
    every process sees the flag. Hand-made here by setting the flag right after the first check."""
    from mjx_hexapod import cli, parallel, pipeline
    from mjx_hexapod.config import override

    cfg = override(cli.preset_config("smoke"), {"experiment.generations": 6, "experiment.target_generations": 2,
                                                 "experiment.generalisation_terrains": 0})
    exp = pipeline.Experiment.create(tmp_path / "run", cfg, "native", progress=False, log=lambda *a: None,
                                     tasks=("source",))
    checks = []

    def any_process(flag):
        checks.append(bool(flag))
        if len(checks) == 1:
            exp._interrupt = True  # the signal, just after the first check
        return bool(flag)

    monkeypatch.setattr(parallel, "any_process", any_process)
    with pytest.raises(pipeline.Interrupted, match="interrupted at source generation 4"):
        exp._run_task("source", pipeline._Progress(6, False, cfg), 0)
    assert checks == [False, True] and len(exp.chunk_log) == 2


@pytest.mark.parametrize("how", ["stop-after", "sigint"])
def test_protocol_benchmark_stop_after_keeps_the_stages_done(how, tmp_path, monkeypatch, capsys):
    """``benchmarks/protocol.py --stop-after 0``: the run stops after its first chunk of the source (as a first
    Ctrl-C would, ``Experiment.request_stop``), and the JSON still has that chunk's stage and says where it
    stopped; the target task never began. A SIGINT (gpu_suite.sh's ``timeout -s INT``) does the same; before,
    it raised KeyboardInterrupt wherever the run was, and no JSON was written. A bad value is refused with
    the option named."""
    from conftest import load_benchmark

    protocol = load_benchmark("protocol")
    out, js = tmp_path / "run", tmp_path / "p.json"
    stop = ["--stop-after", "0"]
    if how == "sigint":
        from mjx_hexapod import pipeline

        stop, prefetch = [], pipeline.Experiment.prefetch

        def prefetch_then_signal(self):  # called by execute once its SIGINT handler is in place
            os.kill(os.getpid(), signal.SIGINT)
            return prefetch(self)

        monkeypatch.setattr(pipeline.Experiment, "prefetch", prefetch_then_signal)
    monkeypatch.setattr(sys, "argv", ["protocol.py", "--out", str(out), "--json", str(js), *stop,
                                      "--preset", "smoke", "--generations", "3", "--target-generations", "1",
                                      "--block", "1", "--backend", "native", "--experiment.fidelity", "false",
                                      "--experiment.generalisation_terrains", "0"])
    assert protocol.main() == 0
    rep = json.loads(js.read_text())
    assert rep["stopped"] == "interrupted at source generation 1; checkpoint saved."
    assert rep["stages"]["source"]["first_chunk_generations"] == 1 and rep["stages"]["source"]["steady_generations"] == 0
    assert "target" not in rep["stages"] and rep["fidelity"] is None
    assert (out / "checkpoints").exists() and not (out / "results.json").exists()
    # a --preset given: its sizes, not the paper-sized run's defaults (before, 5 seeds and 10 families stayed)
    saved = json.loads((out / "config.json").read_text())["config"]
    assert (saved["experiment"]["seeds"], saved["mgg"]["families"]) == (2, 1)
    if how == "sigint":
        assert "SIGINT: finishing the current chunk" in capsys.readouterr().err
        return
    monkeypatch.setattr(sys, "argv", ["protocol.py", "--stop-after", "-1"])
    with pytest.raises(SystemExit):
        protocol.main()
    assert "--stop-after must be >= 0 seconds, not -1.0" in capsys.readouterr().err


def test_progress_bar_names_each_number_and_the_backend_choice_is_explained():
    import io

    from mjx_hexapod import cli, pipeline
    from mjx_hexapod.config import DEFAULT

    bar = pipeline._Progress(200, True, DEFAULT)
    bar.bar.fp = io.StringIO()
    bar.update("target", "rough", 120, 3.21, 2.87, 0.125, 540.0)
    text = str(bar.bar)
    bar.close()
    assert "target (rough)" in text and "120/200" in text  # one bar for both tasks
    assert "best max over runs 3.210" in text and "mean over runs 2.870" in text and "failed 12%" in text
    assert "no GPU visible" in cli.backend_note("auto", "native")  # the test machines have no GPU
    assert "slower" in cli.backend_note("mjx", "mjx") and cli.backend_note("native", "native") is None


@pytest.mark.slow  # MJX on 2 CPU cores: 226 s with a warm compilation cache
def test_two_processes_interrupted_and_resumed_equal_one_process(tmp_path):
    """The smoke run over two processes (one CPU core each, ``--backend mjx``): interrupted by a SIGINT to
    one process, both stop at the same chunk; resumed from process 0's checkpoint, the report and every
    metrics row equal a one-process run's; process 1 writes no report."""
    mjx = ["--preset", "smoke", "--backend", "mjx", "--no-progress"]
    logs = tmp_path / "logs"
    # one core, as each of the two processes (MJX on this CPU: _xla_guard.py, item 2)
    res, rcs = Processes(logs, "one", cmd(*mjx, "--out", str(tmp_path / "one")), 1).finish(1200)
    assert rcs == [0], Processes.tails(res)
    out = tmp_path / "two"
    two = Processes(logs, "run", cmd(*mjx, "--out", str(out)), 2)
    if not two.wait_for_rows(out / "metrics.jsonl", 2):
        res, rcs = two.finish(60)
        pytest.fail(f"the two-process run ended or stalled before its second metrics row (rc {rcs})\n"
                    + Processes.tails(res))
    two.procs[1].send_signal(signal.SIGINT)
    res, rcs = two.finish(900)
    assert rcs == [130, 130], Processes.tails(res)
    assert all("interrupted at" in r[1] for r in res), Processes.tails(res)
    assert not (tmp_path / "two-process1" / "checkpoints").exists()
    res, rcs = Processes(logs, "resume", cmd("--resume", str(out), "--no-progress"), 2).finish(1200)
    assert rcs == [0, 0], Processes.tails(res)
    assert "process 0's checkpoint" in res[1][0] and "the report are process 0's" in res[1][0]
    assert not (tmp_path / "two-process1" / "results.json").exists()
    assert comparable(out) == comparable(tmp_path / "one")

    def rows(folder):
        return [{k: v for k, v in json.loads(line).items() if k != "time"}
                for line in (folder / "metrics.jsonl").read_text().splitlines()]

    assert rows(out) == rows(tmp_path / "one") == rows(tmp_path / "two-process1")
