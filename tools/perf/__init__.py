"""The performance harness: measures the library's stages on the machine it runs on.

    python -m tools.perf --out results/performance [--quick] [--threads N]

It times each stage at three sizes (descriptor extraction, local features, matching, retrieval,
map building, Tasks 2a and 2b, the no-op dry run), compares the matcher and the retrieval with
numpy's float32 matrix product of the same shapes, checks the project's targets, and writes
``performance.csv``, ``performance.png`` / ``.pdf`` (scaling curves) and ``machine.json``.

Modules: ``plan`` (sizes of a run), ``measure`` (timing and the rows it records), ``machine``
(what the machine is; BLAS threads), ``timings`` (each stage's measurement), ``report``
(targets, CSV, figure, summary), ``run`` (one whole run).
"""
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
# The library lives beside the workflow's rule scripts.
if str(REPO / "workflow" / "scripts") not in sys.path:
    sys.path.insert(0, str(REPO / "workflow" / "scripts"))
