# The paper's figures: one wildcard-free rule each, so that a figure is a target by its rule
# name (fig_task1) or its file.

FIGURES = f"{RUN_DIR}/figures"
FIGURE_DESCRIPTORS = sorted({d for dataset in GRID.datasets for d in grid_descriptors(dataset)})


def figure_outputs(stem, caption):
    return {"pdf": report(f"{FIGURES}/{stem}.pdf", category="Figures", caption=caption),
            "png": f"{FIGURES}/{stem}.png"}


def task2_stem(task, feature):
    base = {"task2a": "task2a_local_sfm", "task2b": "task2b_global_map"}[task]
    return base if len(GRID.features) <= 1 else f"{base}_{feature}"


def task2_figures(task):
    return [f"{FIGURES}/{task2_stem(task, feature)}.pdf"
            for feature in GRID.features if task in TASK2]


def figure_targets():
    """The figures of `all` (none without a dataset with query ground truth)."""
    if not evaluated_datasets():
        return []
    return ([f"{FIGURES}/retrieval.pdf", f"{FIGURES}/relevance.pdf",
             f"{FIGURES}/correlation.pdf", f"{FIGURES}/predictiveness.pdf"]
            + ([f"{FIGURES}/failures.pdf", f"{FIGURES}/oracle_gap.pdf"] if TASK2 else [])
            + ([f"{FIGURES}/task1_pose_approximation.pdf"] if "task1" in GRID.tasks else [])
            + task2_figures("task2a") + task2_figures("task2b") + training_figures())


rule figure_retrieval:
    """Plot P@k and R@k per dataset and subset, one line per descriptor."""
    input:
        retrieval=RETRIEVAL_METRICS_TABLE,
    output:
        **figure_outputs("retrieval", "../report/fig_retrieval.rst"),
    params:
        descriptors=FIGURE_DESCRIPTORS,
        relevance="covisibility",
    log:
        f"{LOGS}/figures/retrieval.log",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
    script:
        "../scripts/figure_retrieval.py"


rule figure_relevance:
    """Plot P@k and R@k under both relevance definitions."""
    input:
        retrieval=RETRIEVAL_METRICS_TABLE,
    output:
        **figure_outputs("relevance", "../report/fig_relevance.rst"),
    params:
        descriptors=FIGURE_DESCRIPTORS,
    log:
        f"{LOGS}/figures/relevance.log",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
    script:
        "../scripts/figure_relevance.py"


rule figure_task1:
    """Plot Task 1 accuracy at the low threshold against k, one row per method."""
    input:
        localization=LOCALIZATION_TABLE,
    output:
        **figure_outputs("task1_pose_approximation", "../report/fig_task1.rst"),
    params:
        descriptors=FIGURE_DESCRIPTORS,
        methods=GRID.task1_methods,
        threshold=FIGURE_THRESHOLD,
    log:
        f"{LOGS}/figures/task1.log",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
    script:
        "../scripts/figure_task1.py"


for _task in ("task2a", "task2b"):
    for _feature in GRID.features:

        rule:
            name:
                f"figure_{_task}_{_feature}"
            input:
                localization=LOCALIZATION_TABLE,
            output:
                **figure_outputs(task2_stem(_task, _feature), f"../report/fig_{_task}.rst"),
            params:
                descriptors=FIGURE_DESCRIPTORS,
                task=_task,
                feature=_feature,
                thresholds=TASK2_FIGURE_THRESHOLDS,
            log:
                f"{LOGS}/figures/{_task}_{_feature}.log",
            threads: 1
            resources:
                mem_mb=2000,
                runtime=5,
            script:
                "../scripts/figure_task2.py"


rule figure_correlation:
    """Scatter each task's accuracy against P@k and R@k, with the correlation coefficients."""
    input:
        localization=LOCALIZATION_TABLE,
        retrieval=RETRIEVAL_METRICS_TABLE,
        correlation=CORRELATION_TABLE,
    output:
        **figure_outputs("correlation", "../report/fig_correlation.rst"),
    params:
        descriptors=FIGURE_DESCRIPTORS,
        bounds=BOUNDS,
        relevance="covisibility",
        threshold=FIGURE_THRESHOLD,
        feature=GRID.features[0] if GRID.features else None,
    log:
        f"{LOGS}/figures/correlation.log",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
    script:
        "../scripts/figure_correlation.py"


rule figure_predictiveness:
    """Plot each retrieval measure's AUC for each task's localization, the best one marked."""
    input:
        predictiveness=PREDICTIVENESS_TABLE,
    output:
        **figure_outputs("predictiveness", "../report/fig_predictiveness.rst"),
    params:
        threshold=FIGURE_THRESHOLD,
    log:
        f"{LOGS}/figures/predictiveness.log",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
    script:
        "../scripts/figure_predictiveness.py"


rule figure_failures:
    """Plot why the queries of Tasks 2a and 2b were lost, per descriptor and k."""
    input:
        failures=FAILURES_TABLE,
    output:
        **figure_outputs("failures", "../report/fig_failures.rst"),
    params:
        threshold=FIGURE_THRESHOLD,
        relevance="covisibility",
    log:
        f"{LOGS}/figures/failures.log",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
    script:
        "../scripts/figure_failures.py"


rule figure_oracle_gap:
    """Plot each descriptor's gap to the oracle, split into retrieval and downstream parts."""
    input:
        oracle_gap=ORACLE_GAP_TABLE,
    output:
        **figure_outputs("oracle_gap", "../report/fig_oracle_gap.rst"),
    params:
        threshold=FIGURE_THRESHOLD,
        relevance="covisibility",
    log:
        f"{LOGS}/figures/oracle_gap.log",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
    script:
        "../scripts/figure_oracle_gap.py"


rule fig_retrieval:
    input:
        f"{FIGURES}/retrieval.pdf",


rule fig_relevance:
    input:
        f"{FIGURES}/relevance.pdf",


rule fig_task1:
    input:
        f"{FIGURES}/task1_pose_approximation.pdf",


rule fig_task2a:
    input:
        task2_figures("task2a"),


rule fig_task2b:
    input:
        task2_figures("task2b"),


rule fig_correlation:
    input:
        f"{FIGURES}/correlation.pdf",


rule fig_predictiveness:
    input:
        f"{FIGURES}/predictiveness.pdf",


rule fig_failures:
    input:
        f"{FIGURES}/failures.pdf",


rule fig_oracle_gap:
    input:
        f"{FIGURES}/oracle_gap.pdf",
