# Per-query analyses of the evaluated cells: does a query's retrieval outcome predict its
# localization (predictiveness), why each lost query was lost (failures, the oracle gap), and
# a gallery of the worst queries per dataset.

PREDICTIVENESS_TABLE = LAYOUT.table("predictiveness")
PREDICTIVENESS_BEST = LAYOUT.table("predictiveness_best")
FAILURES_TABLE = LAYOUT.table("failures")
ACCURACY_CI_TABLE = LAYOUT.table("accuracy_ci")
COMPARISONS_TABLE = LAYOUT.table("comparisons")
RETRIEVAL_COMPARISONS_TABLE = LAYOUT.table("retrieval_comparisons")
ORACLE_GAP_TABLE = LAYOUT.table("oracle_gap")
# Every descriptor at its best k against each oracle at its best: an upper bound must bound.
BOUND_CHECK_TABLE = LAYOUT.table("bounds")
ORACLES = [d for d in GRID.descriptors if descriptor_kind(d) == "oracle"]
# The difficulty sweeps' levels among the evaluated datasets (locbench.sweeps.levels), and the
# tables of their curves and of where each descriptor halves.
SWEPT = sweep_levels(DATASETS, [d for d in GRID.datasets if has_query_ground_truth(d)])
DIFFICULTY_TABLE = LAYOUT.table("difficulty")
DIFFICULTY_CURVES_TABLE = LAYOUT.table("difficulty_curves")


def task2_records():
    return [r for r in cell_records() if r["task"] in TASK2]


def gallery_k(task, k):
    """The k of a task's gallery pages asked at k: k itself, else the task's nearest grid k."""
    return min(GRID.k[task], key=lambda grid_k: (abs(grid_k - k), grid_k))


def gallery_pages(dataset, k):
    """One page per task, method or feature and descriptor, at k (or the task's nearest k)."""
    return [r for r in cell_records(localization_cells([dataset]))
            if r["k"] == gallery_k(r["task"], k)]


def analysis_inputs():
    return {"outcomes": QUERY_OUTCOMES_TABLE,
            "datasets": [LAYOUT.dataset_json(d) for d in evaluated_datasets()],
            "rankings": [p for files in ranking_files().values() for p in files.values()],
            "relevance": [p for files in relevance_files().values() for p in files.values()]}


def analysis_targets():
    if not evaluated_datasets():
        return []
    galleries = [LAYOUT.gallery(d, config["gallery"]["k"]) for d in evaluated_datasets()]
    return ([PREDICTIVENESS_TABLE, FAILURES_TABLE, COMPARISONS_TABLE] + galleries
            + ([DIFFICULTY_TABLE] if SWEPT else []))


rule predictiveness_table:
    """Ask of each query whether its own retrieval outcome predicts its localization (ROC AUC)."""
    input:
        **analysis_inputs(),
    output:
        predictiveness=report(PREDICTIVENESS_TABLE, category="Tables",
                              caption="../report/predictiveness.rst"),
        best=PREDICTIVENESS_BEST,
    params:
        cells=cell_records(),
        datasets={d: LAYOUT.dataset_json(d) for d in evaluated_datasets()},
        rankings=ranking_files(),
        relevance=relevance_files(),
        bounds=BOUNDS,
        options=stage_options("predictiveness_table", config),
    log:
        job_log("predictiveness_table"),
    benchmark:
        job_benchmark("predictiveness_table")
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    script:
        "../scripts/predictiveness_table.py"


rule descriptor_comparison_table:
    """Compare every two descriptors: paired differences of accuracy, P@k and R@k with intervals."""
    input:
        **analysis_inputs(),
    output:
        accuracy=report(ACCURACY_CI_TABLE, category="Tables", caption="../report/accuracy_ci.rst"),
        comparisons=report(COMPARISONS_TABLE, category="Tables",
                           caption="../report/comparisons.rst"),
        retrieval=RETRIEVAL_COMPARISONS_TABLE,
        bound_check=BOUND_CHECK_TABLE,
    params:
        cells=cell_records(),
        datasets={d: LAYOUT.dataset_json(d) for d in evaluated_datasets()},
        rankings=ranking_files(),
        relevance=relevance_files(),
        bounds=BOUNDS,
        oracles=ORACLES,
        order=GRID.descriptors,
        options=stage_options("descriptor_comparison_table", config),
    log:
        job_log("descriptor_comparison_table"),
    benchmark:
        job_benchmark("descriptor_comparison_table")
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    script:
        "../scripts/descriptor_comparison_table.py"


rule failures_table:
    """Give each query of Tasks 2a and 2b not localized one cause, and split each gap to the oracle."""
    input:
        **analysis_inputs(),
    output:
        failures=report(FAILURES_TABLE, category="Tables", caption="../report/failures.rst"),
        oracle_gap=ORACLE_GAP_TABLE,
    params:
        cells=task2_records(),
        datasets={d: LAYOUT.dataset_json(d) for d in evaluated_datasets()},
        rankings=ranking_files(),
        relevance=relevance_files(),
        relevance_kind="covisibility",
        oracle=ORACLES[0] if ORACLES else None,
        options=stage_options("failures_table", config),
    log:
        LAYOUT.log("tables", "failures"),
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    script:
        "../scripts/failures_table.py"


rule gallery:
    """Show the worst queries of each cell of a dataset at k: the query, its top k, every outcome."""
    input:
        dataset=dataset_json,
        outcomes=QUERY_OUTCOMES_TABLE,
        rankings=lambda w: list(ranking_files()[w.dataset].values()),
        relevance=lambda w: list(relevance_files()[w.dataset].values()),
    output:
        gallery=directory(LAYOUT.gallery("{dataset}", "{k}")),
    params:
        cells=lambda w: cell_records(localization_cells([w.dataset])),
        pages=lambda w: gallery_pages(w.dataset, int(w.k)),
        rankings=lambda w: ranking_files()[w.dataset],
        relevance=lambda w: relevance_files()[w.dataset],
        threshold=FIGURE_THRESHOLD,
        relevance_kind="covisibility",
        options=stage_options("gallery", config),
    log:
        LAYOUT.log("{dataset}", "gallery_k{k}"),
    threads: 1
    resources:
        mem_mb=2000,
        runtime=20,
    script:
        "../scripts/gallery.py"


rule difficulty_table:
    """Each descriptor's accuracy along each difficulty sweep, and the level where it halves."""
    input:
        accuracy=ACCURACY_CI_TABLE,
    output:
        difficulty=report(DIFFICULTY_TABLE, category="Tables",
                          caption="../report/difficulty.rst"),
        curves=DIFFICULTY_CURVES_TABLE,
    params:
        levels=SWEPT,
        options=stage_options("difficulty_table", config),
    log:
        LAYOUT.log("tables", "difficulty"),
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    script:
        "../scripts/difficulty_table.py"
