# Task 1, pose approximation: a weighted combination of the top-k database poses.
# One job per dataset x descriptor x k writes every method: the methods cost milliseconds,
# a job costs a process start (about a core-second), and adding a k still adds jobs only.

TASK1_RUN_FILES = (("poses", "poses.csv"), ("submission", "submission.txt"),
                   ("errors", "errors.csv"), ("accuracy", "accuracy.csv"))


def task1_outputs(methods):
    base = f"{RESULTS}/{{dataset}}/task1/{{descriptor}}"
    return {f"{method}_{part}": f"{base}/{method}/k{{k}}/{name}"
            for method in methods for part, name in TASK1_RUN_FILES}


def task1_targets():
    return [f"{run_dir(*run)}/poses.csv" for run in localization_runs() if run[1] == "task1"]


rule approximate_poses:
    """Approximate each query pose from its top-k retrieved poses with EWB, BDI and CSI."""
    input:
        dataset=dataset_json,
        ranking=f"{RESULTS}/{{dataset}}/retrieval/{{descriptor}}.h5",
        descriptors=f"{RESULTS}/{{dataset}}/global/{{descriptor}}/descriptors.h5",
    output:
        **task1_outputs(GRID.task1_methods),
    wildcard_constraints:
        descriptor=wildcard_pattern([n for n in DESCRIPTORS if n not in BOUNDS]),
    params:
        methods=GRID.task1_methods,
        task1=config["task1"],
        evaluation=config["evaluation"],
        naming=naming_section,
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
        descriptor=wildcard_pattern(BOUNDS),
    params:
        methods=["ewb"],
        task1=config["task1"],
        evaluation=config["evaluation"],
        naming=naming_section,
    log:
        f"{LOGS}/{{dataset}}/task1/{{descriptor}}_k{{k}}.log",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    script:
        "../scripts/approximate_poses.py"
