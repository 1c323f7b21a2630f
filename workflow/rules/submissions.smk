# The visuallocalization.net submission file of one run, from its job's poses. `all` asks for
# them where they are the results (datasets without query ground truth); elsewhere they are
# made on request, by their path.


def submission_method(wildcards):
    return run_labels(wildcards.task, wildcards.variant)[0]


rule write_submission:
    """Write one run's visuallocalization.net submission file from its job's poses."""
    input:
        poses=lambda w: f"{job_dir(w.dataset, w.task, w.descriptor, w.variant)}/poses.csv",
    output:
        submission=f"{RESULTS}/{{dataset}}/{{task}}/{{descriptor}}/{{variant}}/k{{k}}/submission.txt",
    wildcard_constraints:
        task="task1|task2a|task2b",
        variant=wildcard_pattern([*GRID.task1_methods, *FEATURES]),
    params:
        method=submission_method,
        naming=naming_section,
    log:
        f"{LOGS}/{{dataset}}/{{task}}/{{descriptor}}_{{variant}}_k{{k}}_submission.log",
    localrule: True
    threads: 1
    resources:
        mem_mb=500,
        runtime=5,
    script:
        "../scripts/write_submission.py"
