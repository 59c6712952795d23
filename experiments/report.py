"""docs/results.md from study and run folders: the paper's claims beside ours, ablations, figures.

    python experiments/report.py runs/study runs/paper-gpu --out docs/results.md
    python experiments/report.py runs/study --keep-data docs/data --out docs/results.md   # and keep its data
    python experiments/report.py docs/data/gpu-study-full --update --out docs/results.md  # only these sections

Reads each folder's results.json (a study folder: every condition in it)
without writing there; figures go to the img/ folder beside --out.
"""

import argparse
import sys
from pathlib import Path

import mjx_hexapod  # noqa: F401
from mjx_hexapod import study


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("folders", nargs="+", type=Path)
    p.add_argument("--out", type=Path, default=Path("docs/results.md"))
    p.add_argument("--title", default="Results: does knowledge transfer cut the cost of learning to walk on rough ground?")
    p.add_argument("--preamble", type=Path, default=None, help="a markdown file put under the title")
    p.add_argument("--baselines", type=Path, nargs="*", default=[],
                   help="folders of experiments/baselines.py whose table and figure the report includes")
    p.add_argument("--keep-data", type=Path, default=None, metavar="DEST",
                   help="also copy the JSON the report reads (results.json, study.json, config.json, second "
                        "looks) into DEST/<folder name>/, to make the report again from DEST once the run "
                        "folders are gone (docs/data/)")
    p.add_argument("--update", action="store_true",
                   help="splice the sections of these folders into the existing --out (same headings replaced, "
                        "new conditions beside their study, every other section kept as it is) instead of "
                        "writing a report of these folders alone; the text above the first section is kept "
                        "unless --preamble is given")
    a = p.parse_args(argv)
    if a.update and a.baselines:
        print("error: --update keeps the baselines sections of --out as they are; make them with a full report",
              file=sys.stderr)
        return 2
    if a.update and not a.out.exists():
        print(f"error: --update: {a.out} does not exist (leave out --update to write a new report)", file=sys.stderr)
        return 2
    if a.keep_data is not None:
        try:
            kept = study.keep_report_data(a.folders, a.keep_data)
        except FileExistsError as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        print("kept " + ", ".join(map(str, kept)))
    try:
        results = study.load_results(a.folders)
    except (FileNotFoundError, ValueError) as err:  # not a run or study folder; two runs of one label
        print(f"error: {err}", file=sys.stderr)
        return 2
    text = study.results_markdown(results, a.out.parent / "img", a.title)
    if a.preamble:
        head, _, rest = text.partition("\n\n")
        text = head + "\n\n" + a.preamble.read_text().strip() + "\n\n" + rest
    for folder in a.baselines:
        text = text.rstrip("\n") + "\n\n" + study.baselines_section(folder, a.out.parent / "img") + "\n"
    if a.update:
        text = study.update_report(a.out.read_text(), text, keep_head=a.preamble is None)
    a.out.write_text(text)
    print(f"{'updated' if a.update else 'wrote'} {a.out} ({len(results)} result sets)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
