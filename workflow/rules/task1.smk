# Task 1, pose approximation: a weighted combination of the top-k database poses.
# One job per dataset x descriptor writes every method and k: each costs milliseconds, a job
# costs a process start and the reading of its inputs (about half a core-second).


rule approximate_poses:
    """Approximate each query pose from its top-k retrieved poses with EWB, BDI and CSI, for every k."""
    input:
        dataset=dataset_json,
        ranking=f"{RESULTS}/{{dataset}}/retrieval/{{descriptor}}.h5",
        descriptors=f"{RESULTS}/{{dataset}}/global/{{descriptor}}/descriptors.h5",
    output:
        **job_outputs("task1"),
    wildcard_constraints:
        descriptor=wildcard_pattern([n for n in DESCRIPTORS if n not in BOUNDS]),
    params:
        methods=GRID.task1_methods,
        ks=GRID.k["task1"],
        task1=config["task1"],
        evaluation=config["evaluation"],
    log:
        f"{LOGS}/{{dataset}}/task1/{{descriptor}}.log",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    script:
        "../scripts/approximate_poses.py"


rule approximate_poses_of_bound:
    """Approximate each query pose by EWB of the oracle's or the random ranking's top k, for every k."""
    input:
        dataset=dataset_json,
        ranking=lambda w: ranking_file(w.dataset, w.descriptor, "task1"),
    output:
        **job_outputs("task1"),
    wildcard_constraints:
        descriptor=wildcard_pattern(BOUNDS),
    params:
        methods=["ewb"],
        ks=GRID.k["task1"],
        task1=config["task1"],
        evaluation=config["evaluation"],
    log:
        f"{LOGS}/{{dataset}}/task1/{{descriptor}}.log",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    script:
        "../scripts/approximate_poses.py"
