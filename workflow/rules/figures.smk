# The paper's figures: one wildcard-free rule each, so that a figure is a target by its rule
# name (fig_task1) or its file.

FIGURE_DESCRIPTORS = sorted({d for dataset in GRID.datasets for d in grid_descriptors(dataset)})


def figure_outputs(stem, caption):
    return {"pdf": report(LAYOUT.figure(stem), category="Figures", caption=caption),
            "png": LAYOUT.figure(stem, "png")}


def task2_stem(task, feature):
    base = {"task2a": "task2a_local_sfm", "task2b": "task2b_global_map"}[task]
    return base if len(GRID.features) <= 1 else f"{base}_{feature}"


def task2_figures(task):
    return [LAYOUT.figure(task2_stem(task, feature))
            for feature in GRID.features if task in TASK2]


def figure_targets():
    """The figures of `all` (none without a dataset with query ground truth)."""
    if not evaluated_datasets():
        return []
    return ([LAYOUT.figure(stem) for stem in ("retrieval", "relevance", "correlation",
                                               "predictiveness")]
            + ([LAYOUT.figure("failures"), LAYOUT.figure("oracle_gap")] if TASK2 else [])
            + ([LAYOUT.figure("task1_pose_approximation")] if "task1" in GRID.tasks else [])
            + [LAYOUT.figure("cost_accuracy")]
            + task2_figures("task2a") + task2_figures("task2b") + training_figures()
            + ([LAYOUT.figure("difficulty")] if SWEPT else []))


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
        LAYOUT.log("figures", "retrieval"),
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
        LAYOUT.log("figures", "relevance"),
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
        LAYOUT.log("figures", "task1"),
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
                LAYOUT.log("figures", f"{_task}_{_feature}"),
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
        LAYOUT.log("figures", "correlation"),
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
        LAYOUT.log("figures", "predictiveness"),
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
        LAYOUT.log("figures", "failures"),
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
        LAYOUT.log("figures", "oracle_gap"),
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
    script:
        "../scripts/figure_oracle_gap.py"


rule figure_cost_accuracy:
    """Plot each cell's accuracy against its cost per query, per dataset and task, with the
    Pareto front over the data points and the bounds as references."""
    input:
        cost_per_query=COST_PER_QUERY_TABLE,
    output:
        **figure_outputs("cost_accuracy", "../report/fig_cost_accuracy.rst"),
    params:
        threshold=FIGURE_THRESHOLD,
        bounds=BOUNDS,
    log:
        LAYOUT.log("figures", "cost_accuracy"),
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
    script:
        "../scripts/figure_cost_accuracy.py"


rule figure_difficulty:
    """Plot each task's accuracy against each sweep's level, one line per descriptor."""
    input:
        curves=DIFFICULTY_CURVES_TABLE,
    output:
        **figure_outputs("difficulty", "../report/fig_difficulty.rst"),
    params:
        descriptors=FIGURE_DESCRIPTORS,
    log:
        LAYOUT.log("figures", "difficulty"),
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
    script:
        "../scripts/figure_difficulty.py"


rule fig_retrieval:
    input:
        LAYOUT.figure("retrieval"),


rule fig_relevance:
    input:
        LAYOUT.figure("relevance"),


rule fig_task1:
    input:
        LAYOUT.figure("task1_pose_approximation"),


rule fig_task2a:
    input:
        task2_figures("task2a"),


rule fig_task2b:
    input:
        task2_figures("task2b"),


rule fig_correlation:
    input:
        LAYOUT.figure("correlation"),


rule fig_predictiveness:
    input:
        LAYOUT.figure("predictiveness"),


rule fig_failures:
    input:
        LAYOUT.figure("failures"),


rule fig_oracle_gap:
    input:
        LAYOUT.figure("oracle_gap"),


rule fig_cost_accuracy:
    input:
        LAYOUT.figure("cost_accuracy"),


rule fig_difficulty:
    input:
        LAYOUT.figure("difficulty"),
