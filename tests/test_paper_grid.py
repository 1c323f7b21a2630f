"""The paper's grid (config/paper.yaml) builds its whole DAG on placeholder datasets of the real
sizes (tests/helpers/placeholder.py: kapture text files, no images)."""
import re
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from conftest import REPO, copy_paper_placeholders
from locbench.formats.dataset import DatasetError
from locbench.formats.kapture import read_kapture_dataset
from helpers.placeholder import PAPER_DATASETS, PlaceholderError, PlaceholderSpec, write_placeholder

# Seconds to minutes a test (workflows, networks, whole scenes): the slow tier (README, Tests).
pytestmark = pytest.mark.slow

PAPER = REPO / "config" / "paper.yaml"


@pytest.fixture(scope="module")
def paper():
    with open(PAPER) as f:
        return yaml.safe_load(f)


@pytest.fixture(scope="module")
def workdir(tmp_path_factory, paper, paper_placeholders):
    """A run directory laid out as config/paper.yaml expects: datasets/ and models/."""
    root = tmp_path_factory.mktemp("paper")
    summaries = copy_paper_placeholders(paper_placeholders, root / "datasets")
    # A dry run reads no weights; `all` only checks that the learned local features' files
    # exist (a missing one is left out with a warning).
    for entry in paper["features"].values():
        if "weights" in entry:
            (root / entry["weights"]).parent.mkdir(parents=True, exist_ok=True)
            (root / entry["weights"]).write_bytes(b"")
    return root, summaries


def test_paper_config_matches_the_placeholder_layout(paper):
    for name, spec in PAPER_DATASETS.items():
        entry = paper["datasets"][name]
        assert entry["path"] == f"datasets/{spec.folder}"
        assert entry["query_ground_truth"] is spec.query_poses
        subsets = entry.get("subsets", {})
        assert subsets == ({} if set(spec.query_subsets) == {"all"} else
                           {s: f"query_{s}.txt" for s in spec.query_subsets})
    assert paper["grid"]["datasets"] == ["aachen", "robotcar", "baidu"]
    assert max(max(ks) for ks in paper["grid"]["k"].values()) <= paper["retrieval"]["top_k"]


def test_placeholders_have_the_real_sizes(workdir):
    root, summaries = workdir
    expected = {"aachen": (6697, {"day": 824, "night": 191}, False),
                "robotcar": (20862, {"day": 9282, "night": 2652}, False),
                "baidu": (689, {"all": 2292}, True)}
    read = {}
    for name, (n_mapping, subsets, with_poses) in expected.items():
        spec = PAPER_DATASETS[name]
        files = summaries[name]["subset_files"] or None
        dataset = read[name] = read_kapture_dataset(name, root / "datasets" / spec.folder, files,
                                                    check_files=False)
        assert len(dataset.mapping) == n_mapping
        assert dataset.subsets == list(subsets)
        for subset, count in subsets.items():
            assert sum(subset in q.subsets for q in dataset.queries) == count
        assert len(dataset.queries) == sum(subsets.values())
        assert dataset.has_query_poses is with_poses
        centers = dataset.centers(dataset.mapping)
        assert np.all(np.isfinite(centers)) and np.ptp(centers[:, 0]) > 100.0
    robotcar = read["robotcar"]
    night = [q.name for q in robotcar.queries if "night" in q.subsets]
    assert all(re.fullmatch(r"night(-rain)?/(left|rear|right)/\d{16}\.jpg", n) for n in night)
    assert {im.camera for im in robotcar.mapping} == {"left", "rear", "right"}


def test_placeholder_is_for_dry_runs_only(workdir, tmp_path):
    root, summaries = workdir
    with pytest.raises(DatasetError, match=r"Aachen-Day-Night-v1\.1/mapping/sensors/records_data/"
                                           r"db/1\.jpg: image file .* is missing"):
        read_kapture_dataset("aachen", root / "datasets" / "Aachen-Day-Night-v1.1",
                             summaries["aachen"]["subset_files"])
    with pytest.raises(PlaceholderError, match="multiples of 3"):
        write_placeholder(tmp_path / "rc", PlaceholderSpec("robotcar", "rc", 10, {"day": 3}, False))
    with pytest.raises(PlaceholderError, match=r"subsets of a baidu placeholder are \['all'\]"):
        write_placeholder(tmp_path / "b", PlaceholderSpec("baidu", "b", 10, {"day": 3}, True))


def job_counts(output: str) -> dict[str, int]:
    table = output[output.index("Job stats:"):]
    counts = {}
    for line in table.splitlines()[3:]:
        name, _, count = line.rpartition(" ")
        if not count.isdigit():
            break
        counts[name.strip()] = int(count)
    return counts


@pytest.mark.slow
def test_paper_grid_dag_builds(workdir, paper):
    root, _ = workdir
    start = time.monotonic()
    # Planned as a cluster plans it: through the SLURM profile (its executor, set-threads and
    # set-resources are checked against every job of the sharded grid).
    run = subprocess.run([sys.executable, "-m", "snakemake", "all", "-n", "--snakefile",
                          str(REPO / "Snakefile"), "--configfile", str(PAPER),
                          "--workflow-profile", str(REPO / "profiles" / "slurm"),
                          "--directory", str(root)],
                         cwd=root, capture_output=True, text=True, timeout=600)
    seconds = time.monotonic() - start
    out = run.stdout + run.stderr
    assert run.returncode == 0, out[-3000:]
    assert "left out of 'all'" not in out
    counts = job_counts(out)
    grid = paper["grid"]
    n_data, n_desc, n_feat = (len(grid[k]) for k in ("datasets", "descriptors", "features"))
    k = grid["k"]
    # Task 1: one job per dataset x descriptor x k writes every method.
    assert counts["approximate_poses"] == n_data * n_desc  # every method and k in one job
    # Every heavy stage in the shards paper.yaml sets per dataset (features, matching,
    # localization): every shard is planned, before any job has run.
    shards = {d: paper["datasets"][d]["shards"] for d in grid["datasets"]}
    n_queries = sum(s["localization"] for s in shards.values())
    # Tasks 2a and 2b: one job per query shard x descriptor x feature serves every k, and one
    # gathers the shards of each descriptor x feature.
    assert counts["localize_local_sfm"] == n_queries * n_desc * n_feat
    assert counts["localize_global_map"] == n_queries * n_desc * n_feat
    assert counts["gather_localization"] == 2 * n_data * n_desc * n_feat
    assert counts["match_retrieval_pairs"] == n_queries * n_desc * n_feat
    # The map's pairs in the matching parts, and Baidu's ground-truth pairs in its own.
    assert counts["match_features"] == (sum(s["matching"] for s in shards.values()) * n_feat
                                        + shards["baidu"]["matching"])
    assert counts["extract_local_features"] == sum(s["features"] for s in shards.values()) * n_feat
    assert counts["link_local_feature_shards"] == n_data * n_feat
    # One index per list of match parts a job reads: the map's, each descriptor's database
    # pairs, and Baidu's ground truth.
    assert counts["link_match_parts"] == n_data * n_feat * (1 + n_desc) + 1
    assert counts["import_dataset"] == n_data
    # Retrieval metrics and the covisibility model need query poses: Baidu only.
    assert counts["retrieval_metrics"] == n_desc
    assert counts["ground_truth_model"] == 1
    # The global map: one job per feature of a dataset in one part, else one per part and
    # feature (config/paper.yaml's `maps.parts`), and one partition per dataset in parts.
    parts = {d: paper["datasets"][d].get("maps", {}).get("parts", 1) for d in grid["datasets"]}
    assert parts["aachen"] > 1 and parts["robotcar"] > 1 and parts["baidu"] == 1
    assert counts["build_global_map"] == sum(p == 1 for p in parts.values()) * n_feat
    assert counts["build_global_map_part"] == sum(p for p in parts.values() if p > 1) * n_feat
    assert counts["map_partition"] == sum(p > 1 for p in parts.values())
    part_jobs = re.findall(r"rule build_global_map_part:.*?wildcards: ([^\n]*)", out, re.S)
    assert {w for w in part_jobs if "robotcar" in w} == {
        f"dataset=robotcar, feature={f}, part={i}of{parts['robotcar']}"
        for f in grid["features"] for i in range(1, parts["robotcar"] + 1)}
    assert counts["import_precomputed_descriptors"] == n_data * n_desc  # the authors' features
    # Aachen and RobotCar publish no query poses: each cell's submission file is their result.
    without_poses = [d for d in grid["datasets"] if not paper["datasets"][d]["query_ground_truth"]]
    cells_per_descriptor = (len(grid["task1_methods"]) * len(k["task1"])
                            + n_feat * (len(k["task2a"]) + len(k["task2b"])))
    assert counts["write_submission"] == len(without_poses) * n_desc * cells_per_descriptor == 528
    # The grid is the paper's, not a toy: 9,567 jobs with one map per dataset and feature,
    # then the cost-per-query table and its figure (2); the parts replace Aachen's and
    # RobotCar's maps and add their partitions (2).
    assert counts["total"] == 9567 + 2 + n_feat * (parts["aachen"] + parts["robotcar"] - 2) + 2
    print(f"paper grid: {counts['total']} jobs, dry run {seconds:.1f} s")
    # A guard against planning that grows out of bounds (it took over 600 s before the match
    # parts got link indexes), not a speed goal: 60-80 s alone on a 2-core machine, and the
    # suite runs it beside another test worker.
    assert seconds < 240, f"the dry run of the paper grid took {seconds:.0f} s"


def test_paper_config_is_the_authors_benchmark(paper):
    """The authors' global features as the downloader lays them out, and their registration
    and triangulation (kapture-localization's --config 2)."""
    folders = {"apgem": "AP-GeM-LM18", "delg": "DELG", "densevlad": "densevlad_multi",
               "netvlad": "netvlad_vd16pitts"}
    assert sorted(paper["grid"]["descriptors"]) == sorted(folders)
    for name, folder in folders.items():
        entry = paper["descriptors"][name]
        assert entry == {"kind": "precomputed",
                         "path": f"{{dataset_path}}/global_features/{folder}/global_features"}
    for task in ("task2a", "task2b"):
        assert paper[task] == {"ransac_threshold_px": 20.0, "min_inliers": 4,
                               "min_inlier_ratio": 0.05}
    assert paper["triangulation"]["ignore_two_view_tracks"] is True
    assert paper["triangulation"]["max_reprojection_error_px"] == 12.0
    assert paper["matching"]["verify_query_pairs"] is True
    assert paper["relevance"]["angle"] == "rotation"
