# The run's tables, each gathered from per-job files. Each localization job evaluates its own
# poses (errors.csv, accuracy.csv): a job of its own per pose file would cost a process start for
# milliseconds of work.

LOCALIZATION_TABLE = LAYOUT.table("localization")
RETRIEVAL_METRICS_TABLE = LAYOUT.table("retrieval_metrics")
CORRELATION_TABLE = LAYOUT.table("correlation")
QUERY_OUTCOMES_TABLE = LAYOUT.table("query_outcomes")
MAPS_TABLE = LAYOUT.table("maps")
COST_TABLE = LAYOUT.table("cost")


def evaluated_cells():
    return localization_cells(evaluated_datasets())


def cell_records(cells=None):
    """What the tables of evaluated cells need of each: its labels and its errors file."""
    return [{"dataset": dataset, "task": task, "descriptor": descriptor, "variant": variant,
             "k": k, **dict(zip(("method", "feature"), cell_labels(task, variant))),
             "errors": LAYOUT.job_file(dataset, task, descriptor, variant, "errors")}
            for dataset, task, descriptor, variant, k in (evaluated_cells() if cells is None
                                                          else cells)]


def ranking_files():
    """dataset -> descriptor -> its ranking, and `<oracle>@task1` -> the oracle's ranking for
    Task 1 where it has one (QuerySet.ranking picks it for Task 1's cells)."""
    files = {}
    for dataset in evaluated_datasets():
        files[dataset] = {d: ranking_file(dataset, d) for d in grid_descriptors(dataset)}
        if "task1" in GRID.tasks:
            files[dataset].update({f"{d}@task1": ranking_file(dataset, d, "task1")
                                   for d in grid_descriptors(dataset) if d in TASK1_ORACLES})
    return files


def relevance_files():
    return {dataset: {kind: LAYOUT.relevance(dataset, kind)
                      for kind in ("covisibility", "pose")} for dataset in evaluated_datasets()}


def table_targets():
    return [LOCALIZATION_TABLE, QUERY_OUTCOMES_TABLE, RETRIEVAL_METRICS_TABLE,
            CORRELATION_TABLE, MAPS_TABLE, COST_TABLE] + analysis_targets()


rule localization_table:
    """Gather every cell's accuracy into one table."""
    input:
        parts=list(dict.fromkeys(LAYOUT.job_file(*cell[:4], "accuracy")
                                 for cell in evaluated_cells())),
    output:
        table=report(LOCALIZATION_TABLE, category="Tables", caption="../report/localization.rst"),
    log:
        LAYOUT.log("tables", "localization"),
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    script:
        "../scripts/localization_table.py"


rule query_outcomes_table:
    """Gather every cell's per-query outcomes into one table, the input of the per-query
    analyses."""
    input:
        errors=list(dict.fromkeys(cell["errors"] for cell in cell_records())),
    output:
        table=QUERY_OUTCOMES_TABLE,
    params:
        cells=cell_records(),
    log:
        LAYOUT.log("tables", "query_outcomes"),
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    script:
        "../scripts/query_outcomes_table.py"


rule retrieval_metrics_table:
    """Gather every dataset's and descriptor's P@k and R@k into one table."""
    input:
        parts=[LAYOUT.retrieval_metrics(dataset, descriptor)
               for dataset in evaluated_datasets() for descriptor in grid_descriptors(dataset)],
    output:
        table=report(RETRIEVAL_METRICS_TABLE, category="Tables",
                     caption="../report/retrieval_metrics.rst"),
    log:
        LAYOUT.log("tables", "retrieval_metrics"),
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    script:
        "../scripts/retrieval_metrics_table.py"


rule correlation_table:
    """Correlate each retrieval metric with each task's accuracy over descriptors x k."""
    input:
        outcomes=QUERY_OUTCOMES_TABLE,
        datasets=[LAYOUT.dataset_json(d) for d in evaluated_datasets()],
        rankings=[path for files in ranking_files().values() for path in files.values()],
        relevance=[path for files in relevance_files().values() for path in files.values()],
    output:
        correlation=report(CORRELATION_TABLE, category="Tables",
                           caption="../report/correlation.rst"),
    params:
        cells=cell_records(),
        datasets={d: LAYOUT.dataset_json(d) for d in evaluated_datasets()},
        rankings=ranking_files(),
        relevance=relevance_files(),
        bounds=BOUNDS,
        options=stage_options("correlation_table", config),
    log:
        job_log("correlation_table"),
    benchmark:
        job_benchmark("correlation_table")
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    script:
        "../scripts/correlation_table.py"


rule maps_table:
    """Gather the statistics of every global map into one table."""
    input:
        parts=[path for dataset in GRID.datasets for feature in GRID.features
               if "task2b" in TASK2 for path in map_stats_files(dataset, feature)],
    output:
        table=report(MAPS_TABLE, category="Tables", caption="../report/maps.rst"),
    log:
        LAYOUT.log("tables", "maps"),
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    script:
        "../scripts/maps_table.py"


rule cost_table:
    """Gather the run time and memory of every heavy job into a per-stage cost table."""
    input:
        measurements=[record["file"] for record in cost_measurements()],
    output:
        table=report(COST_TABLE, category="Tables", caption="../report/cost.rst"),
    params:
        jobs=[{key: record[key] for key in ("dataset", "stage", "job")}
              for record in cost_measurements()],
    log:
        LAYOUT.log("tables", "cost"),
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    script:
        "../scripts/cost_table.py"
