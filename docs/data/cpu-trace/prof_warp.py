"""cProfile of Experiment.trace_warp_programs on this CPU (Warp traced, not run): python
docs/data/cpu-trace/prof_warp.py smoke, twice with one MJX_HEXAPOD_CACHE folder (the second is a repeat)."""
import cProfile, pstats, sys, tempfile, time
import mjx_hexapod  # noqa
from mjx_hexapod import cli
from mjx_hexapod.config import override
from mjx_hexapod.pipeline import Experiment
preset = sys.argv[1]
cfg = override(cli.preset_config(preset), {"control.mjx_impl": "warp", "experiment.fidelity": False,
                                            "experiment.generalisation_terrains": 0})
exp = Experiment.create(tempfile.mkdtemp(prefix="prof_warp_") + "/run", cfg, "mjx")
pr = cProfile.Profile(); t = time.time(); pr.enable(); traced = exp.trace_warp_programs(); pr.disable()
print("traced", traced, f"{time.time() - t:.1f} s", flush=True)
st = pstats.Stats(pr); st.sort_stats("cumulative")
st.print_stats(r"(mjx_hexapod|mgg|operators|evolution|rollout|batching.py.*batch_jaxpr|pjit.py.*lower|mlir.py.*lower_jaxpr_to_module|dispatch|interpreters/partial_eval.py.*trace_to_jaxpr)", 45)
