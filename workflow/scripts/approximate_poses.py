"""Rule script: Task 1, approximate every query pose from its top-k retrieved poses, with each
method the rule names (one output set per method)."""
from types import SimpleNamespace

import numpy as np

from locbench import logs
from locbench.dataset import Dataset
from locbench.features_io import read_global_descriptors
from locbench.pose_approximation import approximate_poses
from locbench.query_results import QueryPose, write_run
from locbench.retrieval import read_retrieval

log = logs.setup(snakemake.log[0], snakemake.threads)
w, p = snakemake.wildcards, snakemake.params
k = int(w.k)
dataset = Dataset.read(snakemake.input.dataset)
ranking = read_retrieval(snakemake.input.ranking)
db_poses = np.array([im.pose for im in dataset.mapping], dtype=np.float64)
if "descriptors" in snakemake.input.keys():
    desc = read_global_descriptors(snakemake.input.descriptors)
    query_desc, db_desc = desc["query"][1], desc["mapping"][1]
else:  # the oracle and random bounds have no vectors: EWB only
    query_desc = db_desc = None
for method in p.methods:
    estimates = approximate_poses(method, ranking.indices, query_desc, db_desc, db_poses, k,
                                  alpha=p.alpha)
    results = []
    for qi, (query, (qvec, tvec, _weights)) in enumerate(zip(dataset.queries, estimates)):
        used = [ranking.db_names[j] for j in ranking.indices[qi, :k]]
        results.append(QueryPose(query.name, query.subsets, tuple(qvec), tuple(tvec),
                                 n_retrieved=len(used), retrieved=used))
    outputs = SimpleNamespace(**{part: getattr(snakemake.output, f"{method}_{part}")
                                 for part in ("poses", "submission", "errors", "accuracy")})
    labels = {"dataset": dataset.name, "descriptor": w.descriptor, "feature": "none",
              "task": "task1", "method": method, "k": k}
    write_run(outputs, dataset, results, p.thresholds, labels, p.submission)
    log.info("%s k=%d: %d queries approximated", method, k, len(results))
