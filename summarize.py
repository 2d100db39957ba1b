"""Summarise a sweep of ``train.py -m`` runs: one table, mean and 95 % interval across seeds.

python summarize.py outputs/sweeps/2026-01-01_12-00-00      # prints; writes summary.md/.json there
python summarize.py outputs/sweeps/table1-extended --readme README.md   # also rewrites README's headline table
"""

from __future__ import annotations

import argparse

from torchdh.reports.summary import summarize_sweep, write_readme_table


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("sweep_dir", help="a folder holding runs (each with a results.json), searched recursively")
    parser.add_argument("--no-write", action="store_true", help="only print, do not write summary.md/summary.json")
    parser.add_argument(
        "--readme",
        metavar="FILE",
        help="rewrite the block between <!-- headline-table:begin --> and <!-- headline-table:end --> in FILE",
    )
    args = parser.parse_args(argv)
    summary, text = summarize_sweep(args.sweep_dir, write=not args.no_write)
    print(text)
    if not args.no_write:
        print(f"wrote {args.sweep_dir}/summary.md and summary.json")
    if args.readme:
        note = f"Written by `python summarize.py {args.sweep_dir} --readme {args.readme}`."
        write_readme_table(summary, args.readme, note=note)
        print(f"rewrote the headline table in {args.readme}")


if __name__ == "__main__":
    main()
