"""The fidelity check on the shared smoke run's best gaits (native backend only, so no MJX compile here)."""

import json
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from conftest import load_benchmark

from mjx_hexapod import analysis, cli, evaluation, pipeline
from mjx_hexapod import features as feat
from mjx_hexapod.config import ConfigError, override
from mjx_hexapod.genome import Chromosome, posture_steps
from mjx_hexapod.store import RunStore
from mjx_hexapod.task import HexapodTask


def _best_groups(out, fidelity_starts: int):
    """``(results.json, native Experiment with fidelity_starts, {name: (task, best gaits, GA fitness)})``."""
    res = json.loads((out / "results.json").read_text())
    store = RunStore.open(out)
    store.config = override(store.config, {"experiment.fidelity_starts": fidelity_starts})
    exp = pipeline.Experiment(store, "native", progress=False)
    groups = {name: (task, g, res["best_gaits"][name]["ga_fitness"])
              for name, (task, g, _) in evaluation.results_groups(res).items()}
    return res, exp, groups


def test_fidelity_separates_start_luck_from_the_simulator(smoke_run):
    res, exp, groups = _best_groups(smoke_run[0], 2)
    fid = evaluation.fidelity_checks(groups, exp, jax.random.key(3), other_backend="native")
    assert set(fid) == {"source", "target_transfer", "target_scratch", "overall"}
    # each check's wall time, summed over the groups, is kept beside the run's other timings
    checks = ("same_starts", "other_backend", "converged", "fresh_starts", "unseen_terrains")
    assert {f"fidelity_{c}_s" for c in checks} <= set(exp.timings)
    assert all(exp.timings[f"fidelity_{c}_s"] > 0 for c in checks)
    assert 0 < res["timings"]["validation_s"] <= res["timings"]["evaluation_s"]  # the smoke run's, fidelity off
    assert set(fid["source"]) == {"same_starts", "other_backend", "converged", "fresh_starts"}
    assert set(fid["target_scratch"]) == {"same_starts", "other_backend", "converged", "fresh_starts", "unseen_terrains"}
    for name, checks in fid.items():
        if name == "overall":
            continue
        ga = np.asarray(groups[name][2], float)
        for c, v in checks.items():
            np.testing.assert_allclose(v["drop"], evaluation.relative_drop(ga, v["re"]), rtol=1e-6)
            assert (v["median_drop"], v["worst_drop"]) == (np.median(v["drop"]), np.max(v["drop"]))
        # the "other" backend is the same one here: from the same starts it must give the same numbers
        assert checks["other_backend"]["re"] == checks["same_starts"]["re"]
        assert checks["other_backend"]["vs_same_starts"]["worst_drop"] == 0.0
        assert checks["converged"]["timestep"] == exp.config.control.timestep / 2
        assert checks["converged"]["solver_iterations"] == evaluation.FIDELITY_ITERATIONS
    over = np.concatenate([fid[n][c]["drop"] for n in evaluation.FINAL_GROUPS
                           for c in ("other_backend", "converged")])
    assert fid["overall"]["worst_drop"] == np.max(over) and fid["overall"]["median_drop"] == np.median(over)
    # the source gaits on flat ground: the converged solver changes f by a few per cent, not more
    assert abs(fid["source"]["converged"]["vs_same_starts"]["median_drop"]) < 0.1
    assert fid["source"]["fresh_starts"]["rollouts"] == 2 * 2 * exp.config.fitness.samples  # 2 gaits x 2 starts x E
    text = analysis.summary_table({"fidelity": fid})
    assert "same_starts median" in text and "converged median" in text and "[+0.0% / +0.0%]" in text


def test_the_groups_of_a_task_checked_together_get_the_numbers_of_one_check_per_group(smoke_run):
    """``fidelity_checks`` simulates all groups of a task in one call per check (fewer calls of the padded
    MJX program); since a gait's starts depend on the task's key only, every group's record must equal the one
    it gets checked alone, on every check, the unseen terrains included."""
    _, exp, groups = _best_groups(smoke_run[0], 1)
    # a third target group of other gaits: the scratch gaits in reverse order (not a final group)
    t, g, f = groups["target_scratch"]
    groups["reversed"] = (t, jax.tree.map(lambda x: x[::-1], g), f[::-1])
    together = evaluation.fidelity_checks(groups, exp, jax.random.key(8), other_backend="native")
    assert list(together) == [*groups, "overall"]
    assert "unseen_terrains" in together["target_transfer"] and "unseen_terrains" not in together["reversed"]
    for name in groups:
        alone = evaluation.fidelity_checks({name: groups[name]}, exp, jax.random.key(8), other_backend="native")
        assert together[name] == alone[name], name
    # the reversed group is the scratch group in reverse: same gaits, same starts, same numbers
    for c in ("same_starts", "converged", "fresh_starts"):
        assert together["reversed"][c]["re"] == together["target_scratch"][c]["re"][::-1]


def test_the_jumpstart_gaits_are_rebuilt_exactly_and_get_the_same_second_look(smoke_run):
    """The initial populations rebuilt from the stored features and the run's keys, evaluated again on the
    run's backend, reproduce the recorded generation-0 best of every target run bit for bit; their best gaits
    then get every check but the unseen terrains, and the overall summary stays the final gaits'."""
    out = smoke_run[0]
    res = json.loads((out / "results.json").read_text())
    store = RunStore.open(out)
    exp = pipeline.Experiment(store, "native", progress=False)
    s = exp.config.experiment.seeds
    features = jnp.asarray(res["transfer_features"], jnp.float32)
    assert features.shape == (s, exp.config.experiment.source_trials, feat.n_features(exp.config))
    recorded = [row[0] for row in res["target"]["transfer"]["best"] + res["target"]["scratch"]["best"]]
    groups, check = evaluation.initial_best(exp, features, recorded)
    assert check["same_best"] and check["max_abs_difference"] < 1e-6, check
    np.testing.assert_allclose(np.concatenate([groups["initial_transfer"][2], groups["initial_scratch"][2]]),
                               recorded, rtol=0, atol=1e-6)
    # a wrong record is reported as such, not silently accepted
    _, bad = evaluation.initial_best(exp, features, [r + 0.5 for r in recorded])
    assert not bad["same_best"] and abs(bad["max_abs_difference"] - 0.5) < 1e-5
    # the re-evaluated bests are kept beside the record, whichever record it is compared with
    assert bad["evaluated"] == check["evaluated"] and len(check["evaluated"]) == 2 * s
    np.testing.assert_allclose(check["evaluated"], recorded, rtol=0, atol=1e-6)
    final = {"source": ("source", Chromosome(jnp.asarray(res["best_gaits"]["source"]["postures"], jnp.float32),
                                             jnp.asarray(res["best_gaits"]["source"]["length"], jnp.int32)),
                        res["best_gaits"]["source"]["ga_fitness"])}
    store.config = override(store.config, {"experiment.fidelity_starts": 1})
    exp = pipeline.Experiment(store, "native", progress=False)
    # the scratch runs' initial best twice: both groups see the same starts, so every re-simulated
    # difference is exactly 0 (a look that drew other starts per group would report start noise as an effect)
    same = {"initial_transfer": groups["initial_scratch"], "initial_scratch": groups["initial_scratch"]}
    fid = evaluation.fidelity_checks({**final, **same}, exp, jax.random.key(5), other_backend="native")
    assert set(fid["initial_scratch"]) == {"same_starts", "other_backend", "converged", "fresh_starts"}
    assert fid["overall"]["median_drop"] == float(np.median(
        [fid["source"][c]["drop"] for c in ("other_backend", "converged")]))
    rows = analysis.second_look_rows({"fidelity": fid}, "initial")
    assert [r[0] for r in rows] == [analysis.SECOND_LOOK[c] for c in
                                    ("same_starts", "fresh_starts", "other_backend", "converged")]
    for _, t, sc, d in rows:
        assert t == sc and d["mean"] == 0.0


def test_a_packed_copy_sees_the_starts_of_a_plain_call_with_its_key(smoke_run):
    """On an MJX run the same-starts check goes through the run's packed program (no compilation for a new
    number of gaits) and the other checks call ``task.evaluate`` with ``fold_in(key, 0)``: they are compared
    start for start only if a packed copy and that plain call draw the same starts. Native is deterministic, so
    the two must agree bit for bit, whatever the gaits' places in the padded rows."""
    out = smoke_run[0]
    res = json.loads((out / "results.json").read_text())
    exp = pipeline.Experiment(RunStore.open(out), "native", progress=False)
    rec = res["best_gaits"]["target_scratch"]
    gaits = Chromosome(jnp.asarray(rec["postures"], jnp.float32), jnp.asarray(rec["length"], jnp.int32))
    key = jax.random.key(11)
    task = exp.task("target")
    packed = exp.packed("target")(task, gaits, 2, key)
    plain = task.evaluate(gaits, jax.random.fold_in(key, 0))
    np.testing.assert_array_equal(np.asarray(packed.total)[:, 0], np.asarray(plain.total))
    other = task.evaluate(gaits, jax.random.fold_in(key, 1))  # and another key draws other starts
    assert not np.array_equal(np.asarray(other.total), np.asarray(plain.total))
    np.testing.assert_array_equal(np.asarray(packed.total)[:, 1], np.asarray(other.total))  # copy 1: that key's


def test_the_fidelity_copies_are_more_starts_of_the_same_looks(smoke_run):
    """``experiment.fidelity_copies = C``: the same-starts, other-backend and converged looks take C starts a
    gait, copy c from ``fold_in(k_same, c)``, so copy 0 is the one-copy check's start and the others add
    starts; each look's fitness is the mean over the copies and its failures the sum."""
    res, exp, groups = _best_groups(smoke_run[0], 1)
    source = {"source": groups["source"]}
    one = evaluation.fidelity_checks(source, exp, jax.random.key(4), other_backend="native")["source"]
    exp.store.config = override(exp.store.config, {"experiment.fidelity_copies": 2})
    exp = pipeline.Experiment(exp.store, "native", progress=False)
    two = evaluation.fidelity_checks(source, exp, jax.random.key(4), other_backend="native")["source"]
    k_same = jax.random.fold_in(jax.random.fold_in(jax.random.key(4), 0), 0)  # the source task's
    gaits, e = groups["source"][1], exp.config.fitness.samples
    for check, task in (("same_starts", exp.task("source")),
                        ("converged", exp.task("source", config=evaluation.converged_config(exp.config)))):
        first, second = (task.evaluate(gaits, jax.random.fold_in(k_same, c)) for c in (0, 1))
        np.testing.assert_allclose(one[check]["re"], np.asarray(first.total), rtol=1e-6)
        np.testing.assert_allclose(two[check]["re"], (np.asarray(first.total) + np.asarray(second.total)) / 2,
                                   rtol=1e-6)
        assert two[check]["failed_rollouts"] == int(np.sum(first.failures) + np.sum(second.failures))
        assert (two[check]["rollouts"], two[check]["starts"], one[check]["starts"]) == (2 * len(gaits.length) * e, 2, 1)
    assert two["other_backend"]["re"] == two["same_starts"]["re"]  # the same backend from the same starts
    assert two["fresh_starts"] == one["fresh_starts"]  # not one of the three looks
    with pytest.raises(ConfigError, match="experiment.fidelity_copies"):
        override(exp.config, {"experiment.fidelity_copies": 0})


def test_the_features_kept_in_the_checkpoint_are_the_stored_ones(smoke_run, tmp_path):
    """Runs that predate ``results.json["transfer_features"]`` give their features from the last checkpoint
    (``benchmarks/fidelity.py --groups initial``); a folder without checkpoints gives None."""
    out = smoke_run[0]
    res = json.loads((out / "results.json").read_text())
    exp = pipeline.Experiment(RunStore.open(out), "native", progress=False)
    np.testing.assert_array_equal(exp.checkpointed_features(), np.asarray(res["transfer_features"], np.float32))
    bare = tmp_path / "bare"
    bare.mkdir()
    (bare / "config.json").write_text((out / "config.json").read_text())
    assert pipeline.Experiment(RunStore.open(bare), "native", progress=False).checkpointed_features() is None


def test_start_luck_spreads_are_the_per_start_records_of_the_robust_fitness(short_config):
    """``benchmarks/start_luck.py``: the mean of a gait's single-start records is its robust fitness over
    those starts (``task.evaluate`` with as many samples, same key), and the summary's numbers on hand-made
    records are the textbook ones."""
    from mjx_hexapod.gaits import tripod_gait
    from mjx_hexapod.task import HexapodTask

    mod = load_benchmark("start_luck")
    task = HexapodTask("flat", 0, short_config, "native")
    one = tripod_gait(short_config)
    gaits = jax.tree.map(lambda a: jnp.stack([a, a]), one)
    key = jax.random.key(11)
    per = mod.start_spread(task, gaits, 4, key)
    assert per.shape == (2, 4) and np.ptp(per[0]) > 0  # the starts differ, the two copies do not
    np.testing.assert_array_equal(per[0], per[1])
    np.testing.assert_allclose(per.mean(1), np.asarray(task.evaluate(gaits, key, samples=4, perturb=1.0).total),
                               rtol=1e-6)
    s = mod.summary(np.array([3.0, 2.0]), np.array([[2.0, 4.0, 2.0, 4.0], [-2.0, 2.0, 2.0, 2.0]]), 4, -2.0)
    assert s["mu"] == [3.0, 1.0] and s["fallen_share"] == [0.0, 0.25]
    sd1 = np.std([2.0, 4.0, 2.0, 4.0], ddof=1)
    assert s["sd1"][0] == sd1 and s["sdE"][0] == sd1 / 2 and s["z"][0] == 0.0
    assert s["z"][1] == (2.0 - 1.0) / (np.std([-2.0, 2, 2, 2], ddof=1) / 2)
    assert np.isclose(s["samples_for_5pct"][0], (sd1 / 0.15) ** 2)


def test_validation_chooses_on_one_set_of_starts_and_scores_on_another(smoke_run):
    """Each target run's reported best gait: the candidate (among the GA's best) that does best on the
    selection starts, its fitness the mean over other starts. The run's results.json carries exactly what
    ``validate`` gives again from the run's last checkpoint (native: bit for bit), and the score is the
    chosen gait re-evaluated from the scoring starts."""
    out = smoke_run[0]
    res = json.loads((out / "results.json").read_text())
    store = RunStore.open(out)
    exp = pipeline.Experiment(store, "native", progress=False)
    exp.load_final()
    e = exp.config.experiment
    key = evaluation.validation_key(exp.config)
    groups, rec = evaluation.validate(exp, key)
    assert rec["candidates"] == e.validation_candidates == 2 and rec["starts"] == e.validation_starts
    s = e.seeds
    fit = np.asarray(exp.states["target"].fitness)
    pop = exp.states["target"].population
    for name, sl in (("target_transfer", slice(0, s)), ("target_scratch", slice(s, 2 * s))):
        r = rec[name]
        assert r == {k: v for k, v in res["validation"][name].items()}  # the run's own validation, again
        assert res["best_gaits"][name]["fitness"] == r["fitness"] and res["best_gaits"][name]["ga_fitness"] == r["ga"]
        sel = np.asarray(r["selection"])
        np.testing.assert_array_equal(np.asarray(r["rank"]), sel.argmax(1))
        order = np.argsort(-fit[sl], axis=1, kind="stable")
        np.testing.assert_allclose(r["ga_best"], fit[sl].max(1))
        np.testing.assert_allclose(r["ga"], fit[sl][np.arange(s), order[np.arange(s), r["rank"]]])
        # the chosen gaits are the population's individuals of that rank
        idx = order[np.arange(s), r["rank"]]
        want = jax.tree.map(lambda x: np.asarray(x)[sl][np.arange(s), idx], pop)
        np.testing.assert_array_equal(np.asarray(groups[name][1].postures), want.postures)
        # the score: the chosen gaits from the scoring starts; the selection set saw other starts
        again = exp.packed("target")(exp.task("target"), groups[name][1], e.validation_starts, jax.random.fold_in(key, 1))
        np.testing.assert_array_equal(again.total.mean(1), np.asarray(r["fitness"], np.float32))
        first = exp.packed("target")(exp.task("target"), groups[name][1], e.validation_starts, jax.random.fold_in(key, 0))
        np.testing.assert_array_equal(first.total.mean(1), sel[np.arange(s), r["rank"]].astype(np.float32))
        assert not np.array_equal(first.total, again.total)
    d = res["validation"]["difference"]
    np.testing.assert_allclose(d["per_seed"], np.subtract(rec["target_transfer"]["fitness"],
                                                          rec["target_scratch"]["fitness"]), rtol=1e-6)
    text = analysis.summary_table(res)
    assert "validation: each target run's best gait chosen among its 2 best" in text
    assert rec["backend"] == "native" and "others (native);" in text
    # the validation simulates natively whatever the run's backend (experiment.validation_backend): the same
    # final populations read by an MJX experiment give the same record, bit for bit, without an MJX rollout
    mjx_exp = pipeline.Experiment(RunStore.open(out), "mjx", progress=False)
    mjx_exp.load_final()
    assert mjx_exp.config.experiment.validation_backend == "native"
    assert evaluation.validate(mjx_exp, key)[1] == rec


def test_validation_choice_benchmark_makes_the_validations_choice(smoke_run):
    """``benchmarks/validation_choice.py``: its "validation_mean" choice is the run's validation (the same
    ranks), its "ga_best" rank 0, and every choice is scored on the same independent starts."""
    out = smoke_run[0]
    res = json.loads((out / "results.json").read_text())
    exp = pipeline.Experiment(RunStore.open(out), "native", progress=False)
    exp.load_final()
    cmp = load_benchmark("validation_choice").compare(exp, 2)
    ranks = res["validation"]["target_transfer"]["rank"] + res["validation"]["target_scratch"]["rank"]
    assert cmp["choices"]["validation_mean"]["rank"] == ranks and cmp["choices"]["ga_best"]["rank"] == [0] * len(ranks)
    assert cmp["choices"]["ga_best"]["differs_from_validation"] == sum(x > 0 for x in ranks)
    assert all(c["rollouts"] == len(ranks) * 2 * exp.config.fitness.samples for c in cmp["choices"].values())
    # the selection set it keeps: the validation's own selection means; the choice by falls reads from its counts
    sel = np.asarray(cmp["selection"]["mean"])
    np.testing.assert_allclose(sel, res["validation"]["target_transfer"]["selection"]
                               + res["validation"]["target_scratch"]["selection"], rtol=1e-6)
    failed = np.asarray(cmp["selection"]["failed"])
    fewest = np.asarray(cmp["choices"]["fewest_failures"]["rank"])
    assert (failed[np.arange(len(ranks)), fewest] == failed.min(1)).all()
    # the validation's gaits simulated from the test starts (fold 7 of the validation key), as the script does
    key = evaluation.validation_key(exp.config)
    groups, _ = evaluation.validate(exp, key)
    chosen = jax.tree.map(lambda a, b: jnp.concatenate([a, b]), groups["target_transfer"][1],
                          groups["target_scratch"][1])
    test = exp.packed("target")(exp.task("target"), chosen, 2, jax.random.fold_in(key, 7))
    np.testing.assert_array_equal(np.asarray(cmp["choices"]["validation_mean"]["fitness"], np.float32),
                                  test.total.mean(1))


def test_packed_evaluation_without_padding_gives_the_same_numbers(smoke_run):
    """On the native backend the packed evaluator simulates each (copy, gait) once instead of filling the
    fixed ``[runs, population]`` shape: every field equals the padded program's, bit for bit, for any
    number of gaits, because a gait's starts depend on the key only."""
    out = smoke_run[0]
    exp = pipeline.Experiment(RunStore.open(out), "native", progress=False)
    exp.load_final()
    pop = exp.states["target"].population
    gaits = jax.tree.map(lambda x: np.asarray(x).reshape((-1,) + x.shape[2:])[:7], pop)  # 7: no whole block
    packed, task = exp.packed("target"), exp.task("target")
    key = jax.random.key(11)
    exact = packed(task, gaits, 3, key)
    padded = packed(task, gaits, 3, key, exact=False)
    assert exact.total.shape == (7, 3)
    for a, b in zip(jax.tree.leaves(exact), jax.tree.leaves(padded)):
        np.testing.assert_array_equal(a, b)
    assert len(set(np.round(exact.total[0], 6))) > 1  # the copies saw different starts


def test_validation_settings_are_range_checked():
    base = cli.preset_config("smoke")
    for field, bad, allowed in (("validation_backend", "gpu", "'native' or 'run'"),
                                ("validation_starts", 300, "0..256"), ("validation_candidates", 0, "1..mgg.population")):
        with pytest.raises(ConfigError, match=f"experiment.{field}.*{allowed}"):
            override(base, {f"experiment.{field}": bad})


def test_fall_rate_benchmark_scores_every_run_alike(smoke_run, tmp_path):
    """``benchmarks/fall_rate.py``: the reported best gaits simulated from one fixed set of starts, scored by
    the mean over rollouts whatever the run optimised: a copy of the run that says it optimised a quantile
    gets the same numbers, and they are the task's own evaluation of those gaits."""
    import shutil

    out = smoke_run[0]
    other = tmp_path / "quantile"
    shutil.copytree(out, other, ignore=shutil.ignore_patterns("checkpoints", "*.mp4", "*.png"))
    meta = json.loads((other / "config.json").read_text())
    meta["config"]["fitness"]["aggregate"] = "quantile"
    (other / "config.json").write_text(json.dumps(meta))
    fr = load_benchmark("fall_rate")
    a, b = fr.score(out, 1, 1), fr.score(other, 1, 1)
    assert (a["aggregate_optimised"], b["aggregate_optimised"]) == ("mean", "quantile")
    assert a["backend"] == "native"
    assert a["groups"] == b["groups"]
    res = json.loads((out / "results.json").read_text())
    g = res["best_gaits"]["target_transfer"]
    cfg = RunStore.open(out).config
    task = HexapodTask("rough", cfg.experiment.terrain_seed, cfg, backend="native")
    gaits = Chromosome(np.asarray(g["postures"], np.float32), np.asarray(g["length"], np.int32))
    e = cfg.fitness.samples
    fit = task.evaluate(gaits, jax.random.fold_in(jax.random.key(fr.KEY), 0), samples=e, perturb=True)
    fresh = a["groups"]["target_transfer"]["fresh starts"]
    np.testing.assert_allclose(fresh["gait_means"], np.asarray(fit.total), atol=1e-4)
    assert fresh["failed"] == int(np.asarray(fit.failures).sum()) and fresh["rollouts"] == len(g["length"]) * e
    # every fall's row names a fallen rollout of that gait; the gaits' postures and cycles come with them
    gait_fallen = np.asarray(fit.fallen).sum(-1)
    h = a["how"]["fresh starts"]
    assert len(h.get("falls", [])) == h["fallen"] and h["fallen"] >= gait_fallen.sum()
    for gait, rollout, onset in h.get("falls", []):
        assert 0 <= onset <= a["gaits"]["walk_s"] and rollout < fresh["rollouts"] // len(g["length"])
    n = a["gaits"]["postures"][: len(g["length"])]
    assert n == [int(x) for x in g["length"]]
    assert a["gaits"]["cycle_s"][0] == pytest.approx(n[0] * int(posture_steps(n[0], cfg)) * cfg.control.timestep)
    assert a["groups"]["target_transfer"]["unseen terrains"]["rollouts"] == len(g["length"])
    # --physics: the same gaits and starts, simulated with the config fields given
    soft = fr.score(out, 1, 0, physics={"robot.kp": 4.0})
    assert soft["physics"] == {"robot.kp": 4.0} and "unseen terrains" not in soft["groups"]["target_transfer"]
    task = HexapodTask("rough", cfg.experiment.terrain_seed, override(cfg, {"robot.kp": 4.0}), backend="native")
    fit = task.evaluate(gaits, jax.random.fold_in(jax.random.key(fr.KEY), 0), samples=e, perturb=True)
    np.testing.assert_allclose(soft["groups"]["target_transfer"]["fresh starts"]["gait_means"], np.asarray(fit.total),
                               atol=1e-4)
    assert set(soft["how"]) == {"fresh starts"}


def test_fall_axes_on_hand_made_tumbles():
    """``fall_rate.fall_axes``: rollouts turned over about the torso's own axes, at several headings, are
    told apart (nose up = backward, nose down = forward, roll = sideways), with the onset at the first frame
    past 30 degrees and the time from there to upside down; rollouts that did not fall are left out."""
    from scipy.spatial.transform import Rotation

    fr = load_benchmark("fall_rate")
    frames = 21  # 0.05 s apart; the tumble starts at frame 5 and turns 180 degrees by frame 15

    def tumble(yaw, axis, sign):
        angle = np.clip((np.arange(frames) - 5) / 10, 0, 1) * 179.0 * sign
        eul = np.zeros((frames, 3))
        eul[:, 0] = yaw
        eul[:, {"pitch": 1, "roll": 2}[axis]] = angle
        xyzw = Rotation.from_euler("ZYX", eul, degrees=True).as_quat()
        return xyzw[:, [3, 0, 1, 2]]

    # scipy's pitch (about the body y axis) is positive nose down
    quats = np.stack([tumble(0, "pitch", -1), tumble(120, "pitch", -1), tumble(-60, "pitch", 1),
                      tumble(45, "roll", 1), tumble(200, "roll", -1), tumble(0, "pitch", -1)])
    fallen = np.array([True, True, True, True, True, False])
    h = fr.fall_axes(quats, fallen, 0.05)
    assert (h["fallen"], h["backward"], h["forward"], h["sideways"]) == (5, 2, 1, 2)
    # past 30 degrees: 179 (k - 5) / 10 > 30 first at k = 7; past 90 (upside down) first at k = 11
    assert h["onset_s"] == [0.35] * 5 and h["to_inverted_s"] == [0.2] * 5
    # each fall by its index and onset; placed in cycles of 0.3 s (the first gait) and 0.5 s (the others)
    assert h["falls"] == [[i, 0.35] for i in range(5)]
    assert fr.fall_cycles(h, [0.3, 0.5, 0.5, 0.5, 0.5, 0.5]) == {"falls": 5, "first_second": 5, "first_cycle": 4,
                                                                  "by_cycle": [4, 1]}
    assert fr.fall_cycles({"fallen": 0}, [0.5])["by_cycle"] == []
    assert fr.fall_axes(quats[:1], np.array([False]), 0.05) == {"fallen": 0, "backward": 0, "forward": 0,
                                                                 "sideways": 0}


def test_near_falls_on_hand_made_tilts():
    """``fall_rate.near_falls``: rollouts that pitch to 55 or 70 degrees and come back count past the
    thresholds below their peak; a failed rollout (upside down) never counts, however far it tilted."""
    fr = load_benchmark("fall_rate")
    frames = 9

    def pitch(peak):  # up to the peak at frame 4 and back, about the torso's y axis
        a = np.radians(peak) * np.concatenate([np.linspace(0, 1, 5), np.linspace(1, 0, 5)[1:]])
        return np.stack([np.cos(a / 2), 0 * a, np.sin(a / 2), 0 * a], -1)

    # gait 0: upright, 55, 70, flipped (failed); gait 1: upright, upright, 55, 55
    quats = np.stack([np.stack([pitch(0), pitch(55), pitch(70), pitch(179)]),
                      np.stack([pitch(0), pitch(0), pitch(55), pitch(55)])])
    failed = np.array([[False, False, False, True], [False, False, False, False]])
    nf = fr.near_falls(quats, failed, thresholds=(40.0, 60.0))
    assert (nf["40"]["rollouts"], nf["40"]["gaits"], nf["60"]["rollouts"], nf["60"]["gaits"]) == (4, 2, 1, 1)
    assert nf["40"]["share"] == 4 / 8 and nf["60"]["share"] == 1 / 8
    assert np.isnan(nf["40"]["rho"])  # both gaits tilt past 40 on half their rollouts: no ranking
    assert nf["60"]["rho"] == pytest.approx(1.0)  # the gait that tilts past 60 is the one that fell


def test_fall_rate_compares_runs_gait_by_gait_with_the_exact_test(tmp_path, monkeypatch, capsys):
    """``benchmarks/fall_rate.py`` on kept JSON rows: per-gait fall rates and fitness paired gait by gait, the
    exact Wilcoxon p of hand-made rows (5 pairs, all one way: 2 / 2^5), and gaits that do not pair refused."""
    fr = load_benchmark("fall_rate")

    def row(name, failed, means, rollouts=8):
        groups, at = {}, 0
        for group, n in zip(fr.GROUPS, (3, 2)):
            f, m = failed[at:at + n], means[at:at + n]
            at += n
            look = {"mean_fitness": float(np.mean(m)), "gait_means": m, "rollouts": rollouts * n, "failed": sum(f),
                    "gait_failed": f, "gaits_with_a_fall": sum(x > 0 for x in f), "gaits": n, "causes": {}}
            groups[group] = {"reported_fitness": m, "fresh starts": look}
        return {"run": name, "aggregate_optimised": "mean", "backend": "native", "key": 1, "groups": groups}

    base = row("a", [4, 3, 2, 5, 1], [2.0, 2.1, 2.2, 2.3, 2.4])
    other = row("b", [0, 1, 1, 0, 0], [2.5, 2.3, 2.3, 2.6, 2.45], rollouts=16)  # E twice: twice the rollouts
    c = fr.compare(base, other)["fresh starts"]
    assert c["pairs"] == 5 and c["fall_rate_p"] == pytest.approx(0.0625) and c["fitness_p"] == pytest.approx(0.0625)
    np.testing.assert_allclose(c["fall_rate"], [15 / 40, 2 / 80])
    assert c["fitness_diff"] == pytest.approx(np.mean([0.5, 0.2, 0.1, 0.3, 0.05]))
    # Spearman of the fall rates by hand: ranks 4 3 2 5 1 against 2 4.5 4.5 2 2 (ties at their mean rank)
    assert c["fall_rate_rho"] == pytest.approx(-2.5 / np.sqrt(10 * 7.5))
    # falls and speed: the mean of a gait's rollouts that did not fail, a failed one scoring worst (-2 where the
    # row does not say): base's gaits (2.0 x 8 + 2 x 4) / 4 = 6.0, 4.56, 3.6, 9.467, 3.029 rank as their falls
    fs = fr.falls_and_speed(base, "fresh starts")
    assert fs["rho"] == pytest.approx(1.0) and fs["fall_free"] == 0 and fs["falling"] == 5
    assert np.isnan(fs["upright"][0]) and fs["upright"][1] == pytest.approx(np.mean([6.0, 4.56, 3.6, 28.4 / 3, 21.2 / 7]))
    fo = fr.falls_and_speed({**other, "worst": -2.0}, "fresh starts")
    assert (fo["fall_free"], fo["falling"]) == (3, 2)
    np.testing.assert_allclose(fo["upright"], [np.mean([2.5, 2.6, 2.45]), (2.3 * 16 + 2) / 15])
    np.testing.assert_allclose(fo["mean"], [np.mean([2.5, 2.6, 2.45]), 2.3])
    short = row("c", [0, 1, 1, 0, 0], [2.5, 2.3, 2.3, 2.6, 2.45])
    short["groups"][fr.GROUPS[1]]["fresh starts"].update(gait_failed=[0], gait_means=[2.4], gaits=1, rollouts=8)
    with pytest.raises(ValueError, match="do not pair"):
        fr.compare(base, short)
    files = []
    for r in (base, other):
        files.append(tmp_path / f"{r['run']}.json")
        files[-1].write_text(json.dumps([r]))
    monkeypatch.setattr(sys, "argv", ["fall_rate.py", *map(str, files)])
    assert fr.main() == 0
    out = capsys.readouterr().out
    assert "b against a" in out and "fall rate 37.50% -> 2.50% (p 0.062)" in out, out
    assert "two scales" not in out  # both rows score a failed rollout at -2
    assert c["worst"] == [-2.0, -2.0] and fr.compare(base, {**other, "worst": -10.0})["fresh starts"]["worst"] == [-2.0, -10.0]
    files[-1].write_text(json.dumps([{**other, "worst": -10.0}]))  # a run that scored its falls at -10
    assert fr.main() == 0
    out_w = capsys.readouterr().out
    assert "note: a failed rollout scores -10 in b and -2 in a: the fitness below is on two scales" in out_w, out_w
    assert """--physics '{"fitness.worst": -2}'""" in out_w, out_w
    # the chance of a clean fidelity check (2 x E = 8 rollouts a gait, E = 4 where the row does not say): b's
    # gaits fall on 0, 1, 1, 0, 0 of 16, so each of two fails the check with q = 1 - (15/16)^8
    q = 1 - (15 / 16) ** 8
    assert f"{2 * q:.2f} failed gaits expected, none with a chance of {(1 - q) ** 2:.2f}, two or more {q * q:.2f}" in out
    assert fr.clean_check([0.5, 0.5], 1) == {"rollouts": 1, "expected": 1.0, "clean": 0.25, "two_or_more": 0.25}
    assert fr.clean_check([0.0, 0.0, 0.0]) == {"rollouts": 8, "expected": 0.0, "clean": 1.0, "two_or_more": 0.0}
    assert fr.clean_check([0.1, 0.2, 0.3], 2)["clean"] == pytest.approx((0.9 * 0.8 * 0.7) ** 2)
    # the check at fidelity_copies C: 2 looks of C x E rollouts a gait, counted in gait-looks, by hand: four
    # gait-looks failing with 1/2 each (binomial(4, 1/2): cdf 1/16, 5/16, 11/16, 15/16, 1)
    assert fr.copies_check([0.5, 0.5], 1, 1) == {"rollouts": 1, "looks": 2, "gait_looks": 4, "expected": 2.0,
                                                 "low": 0, "high": 4, "clean": 1 / 16,
                                                 "rate_for_0.9": pytest.approx(-np.log(0.9) / 4)}
    c8 = fr.copies_check([0.1, 0.0, 0.02], 8, 4)  # a clean check: no gait fails in either look
    assert c8["clean"] == pytest.approx(fr.clean_check([0.1, 0.0, 0.02], 64)["clean"])
    assert c8["expected"] == pytest.approx(2 * (1 - 0.9 ** 32) + 2 * (1 - 0.98 ** 32))
    assert "the fidelity check at 8 starts a gait (2 looks of 32 rollouts a gait)" in out
    assert "per-gait drop" not in out and "drop" not in c  # other gaits: a difference, not a drop
    # the same gaits (the same reported fitness) simulated again, e.g. on the other backend: the fidelity check's
    # relative drop per gait, base -> other and reported -> each, median and worst by hand
    again = row("a-mjx", [4, 3, 2, 5, 1], [1.8, 2.1, 2.42, 2.3, 2.16])
    for g in fr.GROUPS:
        again["groups"][g]["reported_fitness"] = base["groups"][g]["reported_fitness"]
    base["groups"][fr.GROUPS[0]]["reported_fitness"] = again["groups"][fr.GROUPS[0]]["reported_fitness"] = [
        2.5, 2.1, 2.2]
    c = fr.compare(base, again)["fresh starts"]
    assert c["drop"] == pytest.approx({"median": 0.0, "worst": 0.1})  # 0.1, 0, -0.1, 0, 0.1
    assert c["reported_drop"][0] == pytest.approx({"median": 0.0, "worst": 0.2})  # 0.2, 0, 0, 0, 0
    assert c["reported_drop"][1] == pytest.approx({"median": 0.0, "worst": 0.28})  # 0.28, 0, -0.1, 0, 0.1
    files = [tmp_path / "a2.json", tmp_path / "a-mjx.json"]
    files[0].write_text(json.dumps([base]))
    files[1].write_text(json.dumps([{**again, "backend": "mjx"}]))
    monkeypatch.setattr(sys, "argv", ["fall_rate.py", *map(str, files)])
    assert fr.main() == 0
    out = capsys.readouterr().out
    assert "a-mjx [mjx] against a (paired" in out, out
    assert ("per-gait drop 0.0% median / 10.0% worst; from the reported fitness 0.0% / 20.0% -> 0.0% / 28.0%"
            in out), out


def test_fall_rate_says_whether_gaits_fall_on_the_same_starts():
    """``fall_rate.shared_starts`` on hand-made falls: gaits all falling on one start give every pair of
    gaits there (far above the independent placement's mean, smallest p the permutations allow); gaits
    falling on starts of their own give no pair; the exact expectation is the permutations' mean, and falls
    are moved only within their terrain's block of starts."""
    fr = load_benchmark("fall_rate")
    together = np.zeros((6, 20), bool)
    together[:, 3] = True
    s = fr.shared_starts(together, permutations=2000)
    assert s["pairs"] == 15 and s["expected"] == pytest.approx(15 * 1 / 20)
    assert s["p"] == pytest.approx(1 / 2001) and s["gaits_falling"] == {0: 19, 6: 1} and s["worst"] == [[3, 6]]
    apart = np.eye(6, 20, dtype=bool)
    a = fr.shared_starts(apart, permutations=2000)
    assert a["pairs"] == 0 and a["p"] == 1.0 and a["ratio"] == 0
    rng = np.random.default_rng(3)
    f = rng.random((5, 12)) < 0.3
    n = f.sum(1)
    exact = (n.sum() ** 2 - (n ** 2).sum()) / 2 / 12
    assert fr.shared_starts(f)["expected"] == pytest.approx(exact)
    # two terrains of 10 starts; all falls on the first: placed within it, the expectation is that of 10 starts
    two = np.zeros((4, 20), bool)
    two[:, 0], two[:2, 1] = True, True
    b = fr.shared_starts(two, blocks=[10, 10], permutations=4000)
    nb = np.array([2, 2, 1, 1])
    assert b["expected"] == pytest.approx((nb.sum() ** 2 - (nb ** 2).sum()) / 2 / 10)
    assert b["pairs"] == 6 + 1
    with pytest.raises(ValueError, match="add to 15"):
        fr.shared_starts(two, blocks=[10, 5])


def test_fidelity_benchmark_looks_at_a_run_folder_and_keeps_its_stage_timings(smoke_run, tmp_path, monkeypatch,
                                                                            capsys):
    """``benchmarks/fidelity.py RUN --json F``: the post-hoc look of every later section of the docs. Its JSON
    holds each group's checks (the final gaits scored by their reported fitness), the jumpstart's check, and
    the seconds of each stage; it prints the summary table and those seconds."""
    out = smoke_run[0]
    res = json.loads((out / "results.json").read_text())
    before = sorted(p.name for p in out.iterdir())
    path = tmp_path / "look.json"
    monkeypatch.setattr(sys, "argv", ["fidelity.py", str(out), "--backend", "native", "--starts", "1",
                                      "--json", str(path)])
    assert load_benchmark("fidelity").main() == 0
    look = json.loads(path.read_text())
    assert sorted(p.name for p in out.iterdir()) == before  # the run folder is read, never written
    fid = look["fidelity"]
    assert set(fid) == {"source", "target_transfer", "target_scratch", "initial_transfer", "initial_scratch",
                        "overall"}
    for name in ("target_transfer", "target_scratch"):
        assert fid[name]["fresh_starts"]["ga"] == res["best_gaits"][name]["fitness"]  # the validated score
    assert look["initial_check"]["same_best"]  # generation 0 rebuilt exactly on the run's own backend
    stages = ("initial_check", "fidelity_same_starts", "fidelity_other_backend", "fidelity_converged",
              "fidelity_fresh_starts", "fidelity_unseen_terrains")
    assert set(look["timings"]) == {f"{s}_s" for s in stages} and all(v > 0 for v in look["timings"].values())
    printed = capsys.readouterr().out
    assert "same_starts median" in printed and printed.rstrip().splitlines()[-1].startswith("seconds: initial_check")


def test_the_fidelity_bars_on_hand_made_checks(tmp_path, capsys, monkeypatch):
    """Each bar of the fidelity issue passes or fails on hand-made records exactly at its threshold, reads
    None where no group has the check, and the script prints the same table for a study's condition."""
    rec = lambda med, worst, gaits=0, failed=0, rollouts=100: {"re": [1.0] * 4, "median_drop": med,
                                                               "worst_drop": worst, "failed_gaits": gaits,
                                                               "failed_rollouts": failed, "rollouts": rollouts}
    fid = {"source": {"other_backend": rec(0.05, 0.15), "converged": rec(0.01, 0.02)},
           "target_transfer": {"other_backend": rec(-0.02, 0.151), "converged": rec(0.051, 0.10, gaits=1),
                               "unseen_terrains": rec(0.1, 0.3, failed=10)},
           "target_scratch": {"other_backend": rec(0.0, 0.0), "converged": rec(0.0, 0.0),
                              "unseen_terrains": rec(0.0, 0.0, failed=11)}}
    met = {bar: ok for bar, _, ok in analysis.fidelity_bars(fid)}
    assert met == {"median drop <= 5%, other backend": True, "median drop <= 5%, converged solver": False,
                   "worst drop <= 15%, other backend": False, "worst drop <= 15%, converged solver": True,
                   "no best gait fails, other backend": True, "no best gait fails, converged solver": False,
                   "at most 10% of unseen-terrain rollouts fail": False}
    values = {bar: v for bar, v, _ in analysis.fidelity_bars(fid)}
    assert values["at most 10% of unseen-terrain rollouts fail"] == {"target_transfer": "10 of 100 (10.0%)",
                                                                   "target_scratch": "11 of 100 (11.0%)"}
    assert values["no best gait fails, converged solver"]["target_transfer"] == "1 of 4 gaits"
    del fid["target_scratch"]["unseen_terrains"]
    fid["target_transfer"]["unseen_terrains"]["failed_rollouts"] = 10  # exactly 10%: met
    assert analysis.fidelity_bars(fid)[-1][2] is True
    assert analysis.fidelity_bars({"source": {}})[0] == ("median drop <= 5%, other backend", {}, None)

    # the script, on a one-condition study folder
    study = tmp_path / "study"
    (study / "default").mkdir(parents=True)
    (study / "study.json").write_text(json.dumps({"conditions": {"default": {"folder": "default"}}}))
    (study / "default" / "results.json").write_text(json.dumps({"fidelity": fid}))
    fidelity_bars = load_benchmark("fidelity_bars")
    monkeypatch.setattr(sys, "argv", ["fidelity_bars.py", str(study), "--json", str(tmp_path / "bars.json")])
    fidelity_bars.main()
    text = capsys.readouterr().out
    assert "## study/default (the run's own check)" in text
    assert "| worst drop <= 15%, other backend | +15.0% | +15.1% | +0.0% | no |" in text
    assert json.loads((tmp_path / "bars.json").read_text())["study/default"][-1][2] is True


def test_protocol_benchmark_splits_the_evaluation_and_sums_target_6():
    """Hand-made timings: the evaluation's parts are kept, other stages are not, and target 6 is the
    unseen-terrain look plus the report; without either it is None."""
    protocol = load_benchmark("protocol")
    timings = {"source_s": 90.0, "validation_s": 5.0, "initial_check_s": 2.0, "fidelity_same_starts_s": 3.0,
               "fidelity_unseen_terrains_s": 4.25, "evaluation_s": 14.25, "report_s": 2.5, "total_s": 200.0}
    parts = protocol.evaluation_parts(timings)
    assert parts == {"validation_s": 5.0, "initial_check_s": 2.0, "fidelity_same_starts_s": 3.0,
                     "fidelity_unseen_terrains_s": 4.25, "unseen_terrains_and_report_s": 6.75}
    assert protocol.evaluation_parts({"report_s": 2.5})["unseen_terrains_and_report_s"] is None


def test_gaits_from_records_inverts_gait_record():
    """``analysis.gaits_from_records`` reads saved best-gait records back as one batch, in order: the gaits
    ``gait_record`` wrote, postures and lengths exactly, with the dtypes a task takes."""
    from mjx_hexapod.analysis import gait_record, gaits_from_records

    a = Chromosome(np.arange(2 * 6 * 18, dtype=np.float32).reshape(2, 6, 18) / 100, np.array([3, 6], np.int32))
    b = Chromosome(-np.ones((1, 6, 18), np.float32), np.array([4], np.int32))
    recs = [json.loads(json.dumps(gait_record(g, [1.0] * len(g.length)))) for g in (a, b)]  # as results.json
    got = gaits_from_records(*recs)
    np.testing.assert_array_equal(got.postures, np.concatenate([a.postures, b.postures]))
    np.testing.assert_array_equal(got.length, [3, 6, 4])
    assert got.postures.dtype == np.float32 and got.length.dtype == np.int32


def test_lever_power_on_hand_made_rates():
    """``benchmarks/lever_power.py``: with no lever the paired test errs in about 5% of trials or less; a lever
    that takes every fall away from gaits that all fall is seen in every trial; a gait population without falls
    gives no power; files whose gaits had different rollouts are refused."""
    lp = load_benchmark("lever_power")
    rates = np.array([0.0] * 6 + [0.004, 0.01, 0.02, 0.05])
    null = lp.power(rates, 256, 10, 2, 1.0, trials=300)
    assert null["wilcoxon"] <= 0.08 and 0.0 <= null["pooled"] <= 1.0
    sure = lp.power(np.full(10, 0.05), 256, 10, 1, 0.0, trials=20)
    assert sure["wilcoxon"] == 1.0 and sure["pooled"] == 1.0 and sure["lever_run_failed"] == 0.0
    assert lp.power(np.zeros(10), 256, 10, 3, 0.5, trials=20)["wilcoxon"] == 0.0
    lo, mid, hi = lp.run_spread(np.full(10, 0.01), 256, 10, trials=500)
    assert lo <= mid <= hi and abs(mid - 25.6) <= 3

    def row(failed, rollouts):
        return {"groups": {"target_transfer": {"fresh starts": {"rollouts": rollouts * len(failed), "gaits": len(failed),
                                                                 "gait_failed": failed, "failed": sum(failed)}}}}

    r, n, totals = lp.gait_rates([row([1, 0], 256), row([2, 3], 256)])
    assert n == 256 and totals == [1, 5] and np.allclose(r, np.array([1, 0, 2, 3]) / 256)
    with pytest.raises(ValueError, match="different rollouts"):
        lp.gait_rates([row([1, 0], 256), row([1], 128)])
    with pytest.raises(ValueError, match="no 'unseen terrains' look"):
        lp.gait_rates([row([1, 0], 256)], "unseen terrains")
