# Task 1, pose approximation: a weighted combination of the top-k database poses.
# One job per dataset x descriptor x k writes every method: the methods cost milliseconds,
# a job costs a process start (about a core-second), and adding a k still adds jobs only.

TASK1_METHODS = ("ewb", "bdi", "csi")
BOUND_DESCRIPTORS = [n for n, d in DESCRIPTORS.items() if d["kind"] in ("oracle", "random")]


def task1_outputs(methods):
    base = f"{RESULTS}/{{dataset}}/task1/{{descriptor}}"
    return {f"{method}_{part}": f"{base}/{method}/k{{k}}/{name}"
            for method in methods
            for part, name in (("poses", "poses.csv"), ("submission", "submission.txt"),
                               ("errors", "errors.csv"), ("accuracy", "accuracy.csv"))}


rule approximate_poses:
    """Approximate each query pose from its top-k retrieved poses with EWB, BDI and CSI."""
    input:
        dataset=dataset_json,
        ranking=f"{RESULTS}/{{dataset}}/retrieval/{{descriptor}}.h5",
        descriptors=f"{RESULTS}/{{dataset}}/global/{{descriptor}}/descriptors.h5",
    output:
        **task1_outputs(TASK1_METHODS),
    wildcard_constraints:
        descriptor=wildcard_pattern([n for n in DESCRIPTORS if n not in BOUND_DESCRIPTORS]),
    params:
        methods=TASK1_METHODS,
        thresholds=config["evaluation"]["thresholds"],
        alpha=config["task1"]["alpha"],
        submission=lambda w: DATASETS[w.dataset],
    log:
        f"{LOGS}/{{dataset}}/task1/{{descriptor}}_k{{k}}.log",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    script:
        "../scripts/approximate_poses.py"


rule approximate_poses_of_bound:
    """Approximate each query pose by EWB of the oracle's or the random ranking's top k."""
    input:
        dataset=dataset_json,
        ranking=f"{RESULTS}/{{dataset}}/retrieval/{{descriptor}}.h5",
    output:
        **task1_outputs(["ewb"]),
    wildcard_constraints:
        descriptor=wildcard_pattern(BOUND_DESCRIPTORS),
    params:
        methods=["ewb"],
        thresholds=config["evaluation"]["thresholds"],
        alpha=config["task1"]["alpha"],
        submission=lambda w: DATASETS[w.dataset],
    log:
        f"{LOGS}/{{dataset}}/task1/{{descriptor}}_k{{k}}.log",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    script:
        "../scripts/approximate_poses.py"
