"""Post-processed rankings (kinds fusion and diverse) on hand-computed examples."""
import numpy as np
import pytest

from locbench.infra.config import with_bases
from locbench.retrieval.postprocess import diverse_ranking, fuse_rankings, pose_redundancy
from locbench.retrieval.ranking import Retrieval, RetrievalError

QUERIES = ["q0"]
DB = [f"db{i}" for i in range(5)]


def ranking(indices, scores, db=DB):
    return Retrieval(QUERIES, list(db), np.array([indices], np.int32),
                     np.array([scores], np.float32))


# Two lists of three over five images; image 4 is in neither, 1 only in A, 3 only in B.
A = ranking([0, 1, 2], [0.9, 0.8, 0.1])   # normalised: 1, 0.875, 0
B = ranking([3, 2, 0], [0.7, 0.6, 0.2])   # normalised: 1, 0.8, 0


def test_fusion_mean_by_hand():
    # mean of normalised scores, a missing image counting 0 in the list that lacks it:
    # 0: (1 + 0) / 2 = .5, 1: .875 / 2, 2: (0 + .8) / 2 = .4, 3: 1 / 2 = .5; 0 and 3 tie,
    # the lower index first.
    indices, scores = fuse_rankings([A, B], "mean", top_k=3)
    assert indices.tolist() == [[0, 3, 1]]
    np.testing.assert_allclose(scores, [[0.5, 0.5, 0.4375]], rtol=1e-6)


def test_fusion_max_by_hand():
    # 0: max(1, 0), 3: 1, 1: .875, 2: max(0, .8): 2 would come fourth.
    indices, scores = fuse_rankings([A, B], "max", top_k=3)
    assert indices.tolist() == [[0, 3, 1]]
    np.testing.assert_allclose(scores, [[1.0, 1.0, 0.875]], rtol=1e-6)


def test_fusion_rrf_by_hand():
    # 1 / (60 + rank): 0 is 1st in A and 3rd in B, 2 is 3rd in A and 2nd in B, 3 is 1st in B
    # only, 1 is 2nd in A only; the images of both lists come first, unlike mean and max.
    indices, scores = fuse_rankings([A, B], "rrf", top_k=3)
    assert indices.tolist() == [[0, 2, 3]]
    np.testing.assert_allclose(scores, [[1 / 61 + 1 / 63, 1 / 63 + 1 / 62, 1 / 61]],
                               rtol=1e-6)
    # A smaller constant weighs the top ranks more: with k = 0, 3's 1/1 beats 2's 1/3 + 1/2.
    indices, _ = fuse_rankings([A, B], "rrf", top_k=3, rrf_k=0)
    assert indices.tolist() == [[0, 3, 2]]


def test_fusion_never_ranks_an_image_no_base_retrieved():
    # Five columns asked, but the lists hold three: the fused list is as long as the longest
    # base's (the union holds at least that many), so image 4, in no list, never enters.
    indices, _ = fuse_rankings([A, B], "mean", top_k=5)
    assert indices.shape == (1, 3) and 4 not in indices


def test_fusion_refuses_other_images_and_one_base():
    other = ranking([0, 1, 2], [0.9, 0.8, 0.1], db=[f"x{i}" for i in range(5)])
    with pytest.raises(RetrievalError, match="netvlad"):
        fuse_rankings([A, other], "mean", top_k=3, names=["densevlad", "netvlad"])
    with pytest.raises(RetrievalError, match="at least two"):
        fuse_rankings([A], "mean", top_k=3)


# Diverse: three near-duplicates (0, 1, 2 at the same place, looking the same way) and one
# image 20 m away (3); the base ranks the duplicates first.
CENTERS = np.array([[0.0, 0, 0], [0.1, 0, 0], [0.0, 0.1, 0], [20.0, 0, 0], [50.0, 0, 0]])
QVECS = np.tile([1.0, 0, 0, 0], (5, 1))  # the same orientation for all
BASE = ranking([0, 1, 2, 3], [0.9, 0.85, 0.8, 0.5])


def test_pose_redundancy_by_hand():
    r = pose_redundancy(CENTERS[[0, 1, 3]], np.tile([0.0, 0, 1], (3, 1)), 10.0, 45.0)
    np.testing.assert_allclose(r, [[1, 0.99, 0], [0.99, 1, 0], [0, 0, 1]], atol=1e-12)


def test_diverse_puts_the_far_candidate_second():
    # relevance (min-max over the four): 1, 0.875, 0.75, 0. With lambda 0.5: first 0 (0.5);
    # then 3: 0.5 * 0 - 0.5 * 0 = 0 beats 1: 0.4375 - 0.5 * 0.99 = -0.0575 and
    # 2: 0.375 - 0.5 * 0.99 = -0.12; then 1, then 2 (their penalty stays 0.99, the
    # largest redundancy to the chosen: 1 and 2 are 0.1 * sqrt(2) m apart, 0.9859 < 0.99).
    indices, scores = diverse_ranking(BASE, CENTERS, QVECS, trade_off=0.5, candidates=4,
                                      distance_m=10.0, angle_deg=45.0)
    assert indices.tolist() == [[0, 3, 1, 2]]
    np.testing.assert_allclose(scores, [[0.5, 0.0, -0.0575, 0.375 - 0.5 * 0.99]], atol=1e-6)
    assert np.all(np.diff(scores[0]) <= 0)


def test_diverse_lambda_one_keeps_the_base_order_and_candidates_cut_the_pool():
    indices, scores = diverse_ranking(BASE, CENTERS, QVECS, trade_off=1.0, candidates=4,
                                      distance_m=10.0, angle_deg=45.0)
    assert indices.tolist() == [[0, 1, 2, 3]]
    # Three candidates leave the far image out of the pool: only the duplicates to reorder.
    indices, _ = diverse_ranking(BASE, CENTERS, QVECS, trade_off=0.5, candidates=3,
                                 distance_m=10.0, angle_deg=45.0)
    assert indices.tolist() == [[0, 1, 2]]


def test_diverse_a_turned_camera_is_not_a_duplicate():
    # Image 1 at the same place as 0 but looking 90 degrees away is not redundant with it
    # (angle beyond angle_deg): it keeps its place before 2, a duplicate of 0.
    qvecs = QVECS.copy()
    qvecs[1] = [np.cos(np.pi / 4), np.sin(np.pi / 4), 0, 0]  # 90 degrees about x
    indices, _ = diverse_ranking(BASE, CENTERS, qvecs, trade_off=0.5, candidates=4,
                                 distance_m=10.0, angle_deg=45.0)
    assert indices.tolist() == [[0, 1, 3, 2]]


def test_with_bases_follows_chains_once():
    descriptors = {"a": {"kind": "netvlad"}, "b": {"kind": "gem"},
                   "f": {"kind": "fusion", "of": ["a", "b"]},
                   "d": {"kind": "diverse", "of": ["f"]}}
    assert with_bases(["d", "a"], descriptors) == ["d", "a", "f", "b"]


def _dataset(tmp_path):
    """One query and the five database images of CENTERS, all looking the same way, as the
    stage reads them (dataset.json)."""
    from locbench.formats.dataset import Camera, Dataset, Image

    def image(name, role, centre):
        return Image(name, role, f"/{name}.png", "cam", (1.0, 0, 0, 0) + tuple(-np.asarray(centre)),
                     ("all",) if role == "query" else ())

    images = [image(name, "mapping", c) for name, c in zip(DB, CENTERS)]
    data = Dataset("posed", {"cam": Camera("PINHOLE", 64, 48, (50.0, 50.0, 32.0, 24.0))},
                   images + [image("q0", "query", (1.0, 0, 0))], ["all"])
    path = tmp_path / "dataset.json"
    data.write(path)
    return str(path)


def test_the_retrieve_stage_ranks_from_the_base_files(tmp_path):
    # The stage as the rule runs it: options from stage_options over the validated config (the
    # schema's defaults of each kind filled in), bases as files in the order of `of`.
    import yaml
    from snakemake.utils import validate

    from conftest import REPO
    from locbench.retrieval.ranking import read_retrieval, write_retrieval
    from locbench.stages import retrieve
    from locbench.wiring.stage_options import stage_options

    with open(REPO / "config" / "config.yaml") as f:
        config = yaml.safe_load(f)
    config["descriptors"]["fused"] = {"kind": "fusion", "of": ["gem", "netvlad"],
                                      "operator": "mean"}
    config["descriptors"]["spread"] = {"kind": "diverse", "of": ["gem"]}
    config["retrieval"] = {"top_k": 4}
    validate(config, str(REPO / "config" / "schema.yaml"))
    dataset = _dataset(tmp_path)
    bases = {}
    for name, r in (("gem", BASE), ("netvlad", B)):
        bases[name] = str(tmp_path / f"{name}.h5")
        write_retrieval(bases[name], r.query_names, r.db_names, r.indices, r.scores)
    for name, of in (("fused", ["gem", "netvlad"]), ("spread", ["gem"])):
        retrieve(dataset=dataset, ranking=str(tmp_path / f"{name}.h5"),
                 pairs=str(tmp_path / f"{name}.txt"), bases=[bases[b] for b in of],
                 **stage_options("retrieve", config, "posed", descriptor=name))
    fused = read_retrieval(tmp_path / "fused.h5")
    expected, _ = fuse_rankings([BASE, B], "mean", top_k=4)
    assert fused.indices.tolist() == expected.tolist()
    assert fused.attrs["of"] == "gem netvlad" and fused.attrs["kind"] == "fusion"
    # lambda 0.5, 50 candidates cut to the base's 4, 10 m and 45 degrees: as by hand above.
    assert read_retrieval(tmp_path / "spread.h5").indices.tolist() == [[0, 3, 1, 2]]
    pairs = (tmp_path / "spread.txt").read_text().splitlines()[1:]  # after the header
    assert [line.split(", ")[1] for line in pairs] == ["db0", "db3", "db1", "db2"]


def test_the_retrieve_stage_ranks_the_bounds_by_their_own_rules(tmp_path):
    """The random bound by its seed and the Task 1 oracle by the thresholds, with no
    descriptor or relevance file (a ranking chain that sent them to the vector or relevance
    branch once failed on the default's first jobs)."""
    import yaml
    from snakemake.utils import validate

    from conftest import REPO
    from locbench.retrieval.ranking import (rank_scores, random_scores, read_retrieval,
                                            task1_oracle_scores)
    from locbench.formats.dataset import Dataset
    from locbench.stages import retrieve
    from locbench.wiring.stage_options import stage_options

    with open(REPO / "config" / "config.yaml") as f:
        config = yaml.safe_load(f)
    config["retrieval"] = {"top_k": 4}
    validate(config, str(REPO / "config" / "schema.yaml"))
    dataset = _dataset(tmp_path)
    data = Dataset.read(dataset)
    retrieve(dataset=dataset, ranking=str(tmp_path / "random.h5"),
             pairs=str(tmp_path / "random.txt"),
             **stage_options("retrieve", config, "posed", descriptor="random"))
    expected, _ = rank_scores(random_scores(1, len(DB), config["seed"]), 4)
    assert read_retrieval(tmp_path / "random.h5").indices.tolist() == expected.tolist()
    options = stage_options("retrieve_for_task1", config, "posed", descriptor="oracle")
    retrieve(dataset=dataset, ranking=str(tmp_path / "oracle.h5"),
             pairs=str(tmp_path / "oracle.txt"), **options)
    expected, _ = rank_scores(task1_oracle_scores(data, options["task1_thresholds"], 4), 4)
    ranked = read_retrieval(tmp_path / "oracle.h5")
    assert ranked.indices.tolist() == expected.tolist()
    assert ranked.attrs["ranked_for"] == "task1"
