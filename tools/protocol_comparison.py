"""The embedded default's registration and triangulation against the authors' (kapture-
localization's --config 2), measured on the acceptance scenes and on Strecha: Tasks 2a and 2b
at k = 5 with SIFT, for the pose oracle, DenseVLAD and the random ranking, one change at a time;
and how often the two readings of the pose-relevance angle disagree.

    python tools/protocol_comparison.py [--out results/protocol_comparison.csv]

The numbers quoted in config/schema.yaml (where the default keeps other values than
config/paper.yaml) come from this script.
"""
import argparse
import dataclasses
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "workflow" / "scripts"))
sys.path.insert(0, str(REPO))  # tools.harness, when run as python tools/protocol_comparison.py

import pandas as pd  # noqa: E402

from locbench import stages  # noqa: E402
from locbench.formats.features_io import read_matches, write_matches  # noqa: E402
from locbench.matching.verification import verify_query_pairs_by_ransac  # noqa: E402
from tools.harness import acceptance as wf  # noqa: E402

K = 5
AUTHORS_REGISTRATION = {"ransac_threshold_px": 20.0, "min_inliers": 4, "min_inlier_ratio": 0.05}
VARIANTS = {
    "default": ({}, {}, False),
    "registration 20 px, 4 inliers, ratio 0.05": (AUTHORS_REGISTRATION, {}, False),
    "two-view tracks dropped": ({}, {"ignore_two_view_tracks": True}, False),
    "query pairs verified by RANSAC": ({}, {}, True),
    "all of the authors'": (AUTHORS_REGISTRATION, {"ignore_two_view_tracks": True}, True),
}


def ransac_verified(run: "wf.Run", shard: str, feature: str) -> str:
    """A copy of a retrieval shard whose query pairs keep only their two-view RANSAC inliers."""
    from locbench.formats.dataset import Dataset
    from locbench.formats.features_io import LocalFeatureReader

    matching = run.options("match_features", feature=feature)["options"]
    matches = read_matches(shard)
    with LocalFeatureReader(run.features_path(feature)) as reader:
        verify_query_pairs_by_ransac(Dataset.read(run.dataset_path), reader, matches,
                                     matches.inlier, matching.query_ransac_threshold_px,
                                     matching.query_min_inliers)
    out = shard.replace(".h5", "-ransac.h5")
    write_matches(out, matches, {"feature": feature})
    return out


def measure(run: "wf.Run", descriptor: str, feature: str = "sift") -> list[dict]:
    rows = []
    query_shard, database_shard = run.retrieval_shard(descriptor, K, feature)
    verified = ransac_verified(run, query_shard, feature)
    for variant, (pose_changes, triangulation_changes, ransac) in VARIANTS.items():
        for task in ("task2a", "task2b"):
            # The rules' options of this dataset, with the variant's changes.
            local_sfm = run.options("localize_local_sfm")
            pose = dataclasses.replace(local_sfm["pose"] if task == "task2a" else
                                       run.options("localize_global_map")["options"],
                                       **pose_changes)
            map_options = run.options("build_global_map")
            filters = dataclasses.replace(map_options["options"], **triangulation_changes)
            with tempfile.TemporaryDirectory() as tmp:
                files = {part: f"{tmp}/{part}.csv" for part in ("poses", "errors", "accuracy")}
                shard = f"{tmp}/shard-1of1.csv"
                common = dict(dataset=str(run.dataset_path),
                              features=run.features_path(feature),
                              ranking=run.retrieval_path(descriptor),
                              matches=[run.matches_path("map", feature), database_shard,
                                       verified if ransac else query_shard],
                              ks=[K], descriptor=descriptor, feature=feature, poses=shard)
                if task == "task2b":
                    if triangulation_changes:
                        index = f"{tmp}/index.npz"
                        stages.build_global_map(
                            dataset=str(run.dataset_path), features=run.features_path(feature),
                            pairs=run.pairs_path("map"), matches=run.matches_path("map", feature),
                            model=f"{tmp}/model", stats=f"{tmp}/stats.json", index=index,
                            feature=feature, options=filters, seed=map_options["seed"])
                    else:
                        index = run.map_index_path(feature)
                    stages.localize_global_map(index=index, options=pose, **common)
                else:
                    stages.localize_local_sfm(pose=pose, model=local_sfm["model"],
                                              triangulation=filters, **common)
                stages.gather_localization(dataset=str(run.dataset_path), shards=[shard],
                                           task=task, descriptor=descriptor, feature=feature,
                                           **run.options("gather_localization"), **files)
                accuracy = pd.read_csv(files["accuracy"])
            for _, row in accuracy[accuracy.subset == "all"].iterrows():
                rows.append({"dataset": run.name, "descriptor": descriptor, "task": task,
                             "variant": variant, "threshold": row.threshold,
                             "accuracy": row.accuracy, "n_queries": row.n_queries})
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="results/protocol_comparison.csv")
    parser.add_argument("--descriptors", nargs="+", default=["oracle", "densevlad", "random"])
    args = parser.parse_args()
    runs = [wf.scene_run(kind) for kind in ("handheld", "driving", "indoor")]
    strecha = REPO.parent / "shared" / "data" / "strecha"
    if strecha.is_dir():
        runs.append(wf.strecha_run(str(strecha)))
    rows = []
    for run in runs:
        for descriptor in args.descriptors:
            rows += measure(run, descriptor)
            print(f"{run.name} {descriptor} done", flush=True)
    table = pd.DataFrame(rows)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(args.out, index=False)
    wide = table.pivot_table(index=["dataset", "descriptor", "task", "threshold"],
                             columns="variant", values="accuracy")
    print(wide.round(3).to_string())
    from locbench.retrieval.relevance import dataset_pose_relevance

    for run in runs:
        r = run.options("pose_relevance")["options"]
        axis, _ = dataset_pose_relevance(run.dataset, r.max_distance_m, r.max_angle_deg,
                                         "optical_axis")
        rotation, _ = dataset_pose_relevance(run.dataset, r.max_distance_m, r.max_angle_deg,
                                             "rotation")
        print(f"{run.name}: pose relevance by optical axes and by rotation disagree on "
              f"{int((axis != rotation).sum())} of {axis.size} (query, database) pairs; "
              f"{axis.sum()} vs {rotation.sum()} relevant")
    return 0


if __name__ == "__main__":
    sys.exit(main())
