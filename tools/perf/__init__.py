"""The performance harness: measures the library's stages on the machine it runs on.

    python -m tools.perf --out results/performance [--quick] [--threads N] [--dry-run]

It times each stage at three sizes (descriptor extraction, local features, R2D2 in bfloat16
and float32, matching, retrieval, map building, Tasks 2a and 2b, the no-op dry run), compares
the matcher and the retrieval with numpy's float32 matrix product of the same shapes, scores
R2D2's match precision in both precisions on the real dataset (../shared/data/strecha), times
the fixed cost of one Task 2 job (a fresh interpreter's imports, reading its inputs), measures
each stage's peak memory in a child process, checks the project's targets, projects the cost
of the paper's grid (config/paper.yaml) from these numbers, and writes ``performance.csv``,
``performance.png`` / ``.pdf`` (scaling curves), ``machine.json``, ``paper_grid_cost.csv`` and
``paper_grid_cost.md``. ``--dry-run`` checks and prints the plan, writes nothing.

Modules: ``plan`` (sizes of a run, targets, the paper's dataset sizes), ``measure`` (timing and
the rows it records), ``machine`` (what the machine is; BLAS threads), ``timings`` (each
stage's measurement), ``strecha`` (R2D2's precision on real images), ``jobs`` (a job's fixed
cost), ``memory`` (peak memory in child processes), ``projection`` (the paper grid's cost),
``report`` (targets, CSV, figure, summary), ``run`` (one whole run), ``dryrun``.
"""
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
# The library lives beside the workflow's rule scripts.
if str(REPO / "workflow" / "scripts") not in sys.path:
    sys.path.insert(0, str(REPO / "workflow" / "scripts"))
