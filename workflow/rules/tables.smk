# The run's tables, each gathered from per-job files. Each localization job evaluates its own
# poses (errors.csv, accuracy.csv): a job of its own per pose file would cost a process start for
# milliseconds of work.

LOCALIZATION_TABLE = LAYOUT.table("localization")
RETRIEVAL_METRICS_TABLE = LAYOUT.table("retrieval_metrics")
CORRELATION_TABLE = LAYOUT.table("correlation")
QUERY_OUTCOMES_TABLE = LAYOUT.table("query_outcomes")
MAPS_TABLE = LAYOUT.table("maps")
COST_TABLE = LAYOUT.table("cost")
COST_PER_QUERY_TABLE = LAYOUT.table("cost_per_query")
# The cost table's jobs that a cell's cost per query reads, by what they do for it.
COST_ROLES = {"encode_global_descriptors": "encode", "retrieve": "retrieve",
              "retrieve_for_task1": "retrieve", "match_retrieval_pairs": "match",
              **{rule: "localize" for rule in LOCALIZATION_RULES.values()}}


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


def query_k_files():
    """Every adaptive ranking's record of its per-query k (rule adaptive_k)."""
    return [LAYOUT.query_k(dataset, d) for dataset in GRID.datasets
            for d in grid_descriptors(dataset) if d in ADAPTIVE]


def cost_jobs():
    """{dataset, role, descriptor, feature, task, job} of every heavy job a cell's cost per
    query reads (COST_ROLES), named as the cost table names it."""
    tasks = {rule: task for task, rule in LOCALIZATION_RULES.items()}
    jobs = []
    for rule, wildcards in heavy_jobs_of_all():
        if rule in COST_ROLES:
            jobs.append({"dataset": wildcards["dataset"], "role": COST_ROLES[rule],
                         "descriptor": wildcards.get("descriptor"),
                         "feature": wildcards.get("feature"),
                         "task": "task1" if rule == "retrieve_for_task1" else tasks.get(rule),
                         "job": HEAVY_JOBS[rule].cost_record(LAYOUT, **wildcards)["job"]})
    return jobs


def retrieval_pair_lists():
    """dataset -> descriptor -> its retrieval pair lists (the pairs its jobs match)."""
    return {dataset: {d: [LAYOUT.retrieval_pairs(dataset, d, side)
                          for side in ("query", "database")] for d in grid_descriptors(dataset)}
            for dataset in evaluated_datasets()} if TASK2 else {}


def cost_descriptors():
    """What a cell's cost needs of every descriptor ranked: its kind, bases and a rerank's
    feature and candidates."""
    keys = ("kind", "of", "feature", "candidates")
    return {d: {key: DESCRIPTORS[d][key] for key in keys if key in DESCRIPTORS[d]}
            for d in ranked_descriptors(GRID.descriptors)}


def table_targets():
    return ([LOCALIZATION_TABLE, QUERY_OUTCOMES_TABLE, RETRIEVAL_METRICS_TABLE,
             CORRELATION_TABLE, MAPS_TABLE, COST_TABLE]
            + ([COST_PER_QUERY_TABLE] if evaluated_datasets() else [])
            + analysis_targets() + query_k_files())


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


rule cost_per_query_table:
    """Each cell's pairs and seconds per query (retrieval, post-processing, matching,
    localization) beside its accuracy at the figures' threshold."""
    input:
        localization=LOCALIZATION_TABLE,
        cost=COST_TABLE,
        poses=list(dict.fromkeys(LAYOUT.job_file(*cell[:4], "poses")
                                 for cell in evaluated_cells())),
        datasets=[LAYOUT.dataset_json(d) for d in evaluated_datasets()],
        pairs=[path for lists in retrieval_pair_lists().values() for paths in lists.values()
               for path in paths],
    output:
        table=report(COST_PER_QUERY_TABLE, category="Tables",
                     caption="../report/cost_per_query.rst"),
    params:
        cells=[{key: cell[key] for key in ("dataset", "task", "descriptor", "method",
                                           "feature", "k")}
               | {"poses": LAYOUT.job_file(cell["dataset"], cell["task"], cell["descriptor"],
                                           cell["variant"], "poses")}
               for cell in cell_records()],
        jobs=cost_jobs(),
        pair_lists=retrieval_pair_lists(),
        descriptors=cost_descriptors(),
        bounds=BOUNDS,
        threshold=FIGURE_THRESHOLD,
    log:
        LAYOUT.log("tables", "cost_per_query"),
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    script:
        "../scripts/cost_per_query_table.py"
