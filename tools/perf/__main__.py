"""python -m tools.perf --out results/performance [--quick] [--threads N] [--no-snakemake]
[--dry-run]

Writes performance.csv, performance.png, performance.pdf, machine.json and the paper grid's
projected cost (paper_grid_cost.csv, paper_grid_cost.md) under --out and prints a summary
table with the targets and the projection. --quick is a smoke run (about a minute) on a tiny
scene with reduced descriptor parameters: its numbers are not the harness's. --dry-run checks
the plan, the configs and the inputs and prints what would be measured and written, then exits
without measuring or writing.
"""
import argparse
import os
import sys


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.perf",
                                     description="Measure the library's stages on this machine.")
    parser.add_argument("--out", required=True, help="output folder (e.g. results/performance)")
    parser.add_argument("--quick", action="store_true", help="tiny sizes: a smoke run")
    parser.add_argument("--threads", type=int, default=1,
                        help="compute threads of torch, numpy's BLAS and OpenCV (default 1: the "
                             "machine is shared)")
    parser.add_argument("--no-snakemake", action="store_true",
                        help="leave out the `snakemake -n all` timing")
    parser.add_argument("--dry-run", action="store_true",
                        help="check the plan, configs and inputs; print what would be measured "
                             "and written; measure and write nothing")
    args = parser.parse_args(argv)
    if args.threads < 1:
        parser.error(f"--threads must be >= 1, got {args.threads}")
    if args.dry_run:
        from .dryrun import dry_run
        from .plan import PerfError

        try:
            print(dry_run(args.out, quick=args.quick, threads=args.threads,
                          snakemake=not args.no_snakemake))
        except PerfError as error:
            print(f"python -m tools.perf: {error}", file=sys.stderr)
            return 2
        return 0
    # Before numpy and torch load, so that their pools start at this size (set again at run).
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(args.threads)
    from .run import run_performance

    result = run_performance(args.out, quick=args.quick, threads=args.threads,
                             snakemake=not args.no_snakemake,
                             log=lambda message: print(message, flush=True))
    print()
    print(result["summary"])
    print()
    print("Paper grid (config/paper.yaml), projected: CPU-hours per dataset, peak memory (GB)")
    print(result["projection"])
    print()
    print(f"{result['seconds']:.0f} s; wrote {result['csv']}, {result['png']}, {result['pdf']}, "
          f"{result['machine']}, {result['projection_csv']}, {result['projection_md']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
