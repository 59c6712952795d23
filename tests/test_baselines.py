"""Baselines at equal evaluations: the budget arithmetic (no evosax needed) and the script where evosax is installed."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mjx_hexapod import baselines, cli
from mjx_hexapod.config import override

ROOT = Path(__file__).resolve().parents[1]


def test_budget_is_mggs_evaluations_per_run():
    cfg = override(cli.preset_config("smoke"), {"mgg.families": 3, "experiment.generations": 7})
    assert baselines.budget(cfg) == 20 + 7 * 3 * (4 + 2)  # population + generations x families x (children + parents)
    plain = override(cfg, {"mgg.reevaluate": False})
    assert baselines.budget(plain) == 20 + 7 * 3 * 4


def _part(tasks, budget=26, config=None):
    row = {"best": [[1.0, 2.0]], "evaluations": [20, budget], "final": None}
    return {"budget": budget, "runs": 1, "postures": 3, "config": config or {"experiment": {"seeds": 1}},
            "tasks": {t: {"MGG": dict(row), "CMA_ES": dict(row)} for t in tasks}}


def test_merge_joins_the_tasks_of_separate_calls_and_refuses_other_comparisons():
    merged = baselines.merge([_part(["source"]), _part(["target"])])
    assert list(merged["tasks"]) == ["source", "target"] and merged["budget"] == 26
    assert merged["tasks"]["target"] == _part(["target"])["tasks"]["target"]
    with pytest.raises(ValueError, match="'budget': 30 against 26"):
        baselines.merge([_part(["source"]), _part(["target"], budget=30)])
    with pytest.raises(ValueError, match="'config'"):
        baselines.merge([_part(["source"]), _part(["target"], config={"experiment": {"seeds": 2}})])
    with pytest.raises(ValueError, match="task 'source' is in more than one part"):
        baselines.merge([_part(["source"]), _part(["source", "target"])])


def test_script_runs_mgg_and_evosax_at_equal_evaluations(tmp_path):
    pytest.importorskip("evosax")
    from conftest import script_env

    out = tmp_path / "baselines"
    p = subprocess.run([sys.executable, str(ROOT / "experiments" / "baselines.py"), "--preset", "smoke",
                        "--backend", "native", "--no-progress", "--seeds", "2", "--source-trials", "1",
                        "--generations", "2", "--tasks", "source", "--strategies", "CMA_ES", "SimpleGA",
                        "--control.mjx_impl", "auto", "--out", str(out)],
                       capture_output=True, text=True, timeout=400, env=script_env(), cwd=ROOT)
    assert p.returncode == 0, p.stderr[-3000:]
    res = json.loads((out / "baselines.json").read_text())
    assert res["config"]["control"]["mjx_impl"] == "jax"  # "auto" saved as what it chose on this CPU
    budget = 20 + 2 * 1 * (4 + 2)  # smoke: 4 children and the 2 re-evaluated parents a generation
    assert res["budget"] == budget and res["runs"] == 2
    rows = res["tasks"]["source"]
    assert set(rows) == {"MGG", "CMA_ES", "SimpleGA"}
    assert rows["MGG"]["evaluations"][-1] == budget
    for name in ("CMA_ES", "SimpleGA"):
        used = rows[name]["evaluations"][-1]
        assert budget - 6 < used <= budget, (name, used)  # whole generations of 6 within MGG's budget
    for r in rows.values():
        best = np.asarray(r["best"])
        assert best.shape[0] == 2 and np.all(np.diff(best, axis=1) >= 0)  # best so far never decreases
        assert np.all(np.isfinite(best))
        again = np.asarray(r["second_look"])  # the best solution re-evaluated from new starts
        assert again.shape == (2,) and np.all(np.isfinite(again))
        conv = np.asarray(r["converged_look"])  # and with the converged solver at half the timestep
        assert conv.shape == (2,) and np.all(np.isfinite(conv)) and not np.array_equal(conv, again)
        sol = r["solutions"]  # the solution itself, so anyone can simulate it again
        assert np.asarray(sol["postures"]).shape == (2, 6, 18) and len(sol["length"]) == 2
    from mjx_hexapod.config import from_dict
    from mjx_hexapod.genome import Chromosome
    from mjx_hexapod.task import HexapodTask
    task = HexapodTask("flat", 0, from_dict(res["config"]), "native")
    sol = rows["CMA_ES"]["solutions"]
    kept = Chromosome(np.asarray(sol["postures"], np.float32), np.asarray(sol["length"], np.int32))
    np.testing.assert_allclose(baselines.second_look(task, kept), rows["CMA_ES"]["second_look"], rtol=1e-5)
    assert "| source | CMA_ES |" in (out / "baselines.md").read_text()
    assert (out / "baselines.png").stat().st_size > 10_000
    from mjx_hexapod import study
    section = study.baselines_section(out, tmp_path / "img")
    assert "## Baselines at equal evaluations" in section and f"{budget} evaluations a run" in section
    assert "| source | MGG |" in section and (tmp_path / "img" / "baselines_baselines.png").exists()
    # a stopped run (baselines.partial.json only) is reported as partial, with the methods that finished
    part = tmp_path / "stopped"
    part.mkdir()
    del res["tasks"]["source"]["SimpleGA"]
    (part / "baselines.partial.json").write_text(json.dumps(res))
    section = study.baselines_section(part)
    assert "**Partial**" in section and "| source | CMA_ES |" in section and "SimpleGA" not in section
    # two calls' folders joined by --merge into a new one (no simulation); an existing folder is refused
    src, tgt = tmp_path / "src", tmp_path / "tgt"
    for folder, task in ((src, "source"), (tgt, "target")):
        folder.mkdir()
        (folder / "baselines.json").write_text(json.dumps({**res, "tasks": {task: res["tasks"]["source"]}}))
    merge = [sys.executable, str(ROOT / "experiments" / "baselines.py"), "--merge", str(src), str(tgt), "--out"]
    p = subprocess.run(merge + [str(tmp_path / "joined")], capture_output=True, text=True, timeout=120,
                       env=script_env(), cwd=ROOT)
    assert p.returncode == 0, p.stderr[-3000:]
    joined = json.loads((tmp_path / "joined" / "baselines.json").read_text())
    assert list(joined["tasks"]) == ["source", "target"] and joined["merged_from"] == [str(src), str(tgt)]
    assert "| target | CMA_ES |" in (tmp_path / "joined" / "baselines.md").read_text()
    joined_section = study.baselines_section(tmp_path / "joined")
    # each comparison's section names its folder, so two in one report have headings of their own
    assert joined_section.startswith("## Baselines at equal evaluations (joined)\n")
    assert "Joined from 2 calls" in joined_section
    (tmp_path / "joined" / "baselines.png").unlink()  # kept without its figure: drawn again from the curves
    assert "baselines_joined.png" in study.baselines_section(tmp_path / "joined", tmp_path / "img2")
    assert (tmp_path / "img2" / "baselines_joined.png").stat().st_size > 10_000
    p = subprocess.run(merge + [str(src)], capture_output=True, text=True, timeout=120, env=script_env(), cwd=ROOT)
    assert p.returncode == 2 and "refusing to overwrite" in p.stderr
