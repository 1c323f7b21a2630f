"""Adaptive top k (kind adaptive): the per-query k by hand, the file that stores it, and the
stages that read it (retrieval metrics, Task 1, the pairs Tasks 2a/2b match, Task 2's images),
each using a query's top min(k, k_q) and no more."""
import numpy as np
import pytest

from helpers.configs import default_config
from locbench.infra.config import ConfigError, resolve_grid
from locbench.retrieval.postprocess import adaptive_query_k
from locbench.retrieval.ranking import (NOT_RETRIEVED, Retrieval, RetrievalError,
                                        read_retrieval, write_retrieval)

DB = [f"db{i}" for i in range(6)]
QUERIES = ["q0", "q1", "q2"]
# Three queries, base lists of five over six images, scores descending.
BASE = Retrieval(QUERIES, DB,
                 np.array([[4, 2, 0, 5, 1], [0, 1, 2, 3, 4], [5, 4, 3, 2, 1]], np.int32),
                 np.array([[0.9, 0.8, 0.65, 0.6, 0.1],     # 0.7 x 0.9 = 0.63: three kept
                           [0.5, 0.2, 0.1, 0.05, 0.0],     # 0.35: one kept, min_k makes 2
                           [0.4, 0.39, 0.38, 0.37, 0.36]],  # 0.28: all five kept
                          np.float32))


def test_adaptive_k_by_hand():
    assert adaptive_query_k(BASE, 0.7, 2).tolist() == [3, 2, 5]
    # max_k caps the third; min_k 1 lets the second keep its one image.
    assert adaptive_query_k(BASE, 0.7, 1, max_k=4).tolist() == [3, 1, 4]
    # ratio 0 keeps the whole list, ratio 1 only the images tied with the best (then min_k).
    assert adaptive_query_k(BASE, 0.0, 1).tolist() == [5, 5, 5]
    assert adaptive_query_k(BASE, 1.0, 1).tolist() == [1, 1, 1]
    # 0.8 x 0.9 = 0.72 keeps 0.9 and 0.8: an image scoring the threshold itself is kept.
    assert adaptive_query_k(BASE, 0.8 / 0.9 * 0.999999, 1)[0] == 2
    # min_k larger than the list: the whole list.
    assert adaptive_query_k(BASE, 0.7, 9).tolist() == [5, 5, 5]


def test_adaptive_k_without_a_positive_top_score_keeps_max_k_and_refusals():
    flat = Retrieval(["q"], DB, np.array([[0, 1, 2]], np.int32),
                     np.array([[0.0, -0.5, -0.9]], np.float32))
    assert adaptive_query_k(flat, 0.7, 1).tolist() == [3]
    assert adaptive_query_k(flat, 0.7, 1, max_k=2).tolist() == [2]
    with pytest.raises(RetrievalError, match="ratio must be in"):
        adaptive_query_k(BASE, 1.5, 1)
    with pytest.raises(RetrievalError, match="min_k must be >= 1"):
        adaptive_query_k(BASE, 0.5, 0)
    with pytest.raises(RetrievalError, match=r"max_k \(2\) must be >= min_k \(3\)"):
        adaptive_query_k(BASE, 0.5, 3, max_k=2)


def test_the_ranking_file_stores_the_per_query_k_and_readers_cut_there(tmp_path):
    path = tmp_path / "adaptive.h5"
    write_retrieval(path, QUERIES, DB, BASE.indices, BASE.scores, {"kind": "adaptive"},
                    query_k=np.array([3, 2, 5]))
    ranked = read_retrieval(path)
    assert ranked.query_k.tolist() == [3, 2, 5]
    assert ranked.depths(4).tolist() == [3, 2, 4] and ranked.depths().tolist() == [3, 2, 5]
    assert ranked.retrieved_names(0, 5) == ["db4", "db2", "db0"]
    assert ranked.retrieved_names("q1", 1) == ["db0"]
    assert ranked.retrieved_names(2, 4) == ["db5", "db4", "db3", "db2"]
    cut = ranked.cut_indices()
    assert cut[1].tolist() == [0, 1] + [NOT_RETRIEVED] * 3 and cut[2].tolist() == [5, 4, 3, 2, 1]
    # Without a per-query k nothing is cut; a bad one is refused naming the file.
    write_retrieval(tmp_path / "plain.h5", QUERIES, DB, BASE.indices, BASE.scores)
    plain = read_retrieval(tmp_path / "plain.h5")
    assert plain.query_k is None and plain.depths(4).tolist() == [4, 4, 4]
    with pytest.raises(RetrievalError, match="bad.h5: query_k must be >= 1"):
        write_retrieval(tmp_path / "bad.h5", QUERIES, DB, BASE.indices, BASE.scores,
                        query_k=np.array([3, 0, 5]))
    with pytest.raises(RetrievalError, match="query_k must be 3 integers"):
        write_retrieval(tmp_path / "bad.h5", QUERIES, DB, BASE.indices, BASE.scores,
                        query_k=np.array([3, 2]))


def test_precision_and_recall_with_fewer_than_k_retrieved_by_hand():
    """trec_eval's convention: a position a query did not retrieve is not relevant, and P@k
    still divides by k."""
    from locbench.retrieval.precision_recall import per_query_retrieval, precision_recall_at_k

    ranked = Retrieval(QUERIES, DB, BASE.indices, BASE.scores, query_k=np.array([3, 2, 5]))
    relevant = np.zeros((3, 6), bool)
    relevant[0, [4, 5]] = True  # q0: its 1st and its 4th (beyond its k = 3)
    relevant[1, [2]] = True     # q1: only its 3rd, beyond its k = 2
    relevant[2, [5, 3]] = True  # q2: its 1st and 3rd
    contributions = per_query_retrieval(ranked.cut_indices(), relevant, 4)
    np.testing.assert_allclose(contributions["P@k"], [1 / 4, 0 / 4, 2 / 4])
    np.testing.assert_allclose(contributions["R@k"], [1, 0, 1])
    (row,) = precision_recall_at_k(ranked.cut_indices(), relevant, [4])
    assert row["P@k"] == pytest.approx(0.25) and row["R@k"] == pytest.approx(2 / 3)
    # The whole lists, uncut, would count q0's 4th and q1's 3rd.
    uncut = per_query_retrieval(ranked.indices, relevant, 4)
    np.testing.assert_allclose(uncut["P@k"], [2 / 4, 1 / 4, 2 / 4])


def test_task1_combines_only_a_query_s_own_top_images():
    from locbench.localization.pose_approximation import approximate_poses

    # Database cameras looking the same way, centred at x = 0, 1, ..., 5.
    db_poses = np.array([[1.0, 0, 0, 0, -x, 0, 0] for x in range(6)])
    ranked = Retrieval(QUERIES, DB, BASE.indices, BASE.scores, query_k=np.array([3, 2, 5]))
    estimates = approximate_poses("ewb", ranked.indices, None, None, db_poses, 4, alpha=8,
                                  depths=ranked.depths(4))
    centres = [-tvec[0] for _, tvec, _ in estimates]  # identity rotations: c = -t
    # q0: mean of images 4, 2, 0; q1: of 0, 1; q2: of its top 4, 5, 4, 3, 2.
    np.testing.assert_allclose(centres, [2.0, 0.5, 3.5])
    assert [len(w) for *_, w in estimates] == [3, 2, 4]




def test_adaptive_defaults_and_config_refusals_name_the_entry():
    config = default_config(ad={"kind": "adaptive", "of": ["netvlad"]})
    entry = config["descriptors"]["ad"]
    assert (entry["ratio"], entry["min_k"]) == (0.7, 3) and "max_k" not in entry
    config["grid"]["descriptors"].append("ad")
    resolve_grid(config)
    with pytest.raises(Exception, match=r"\['netvlad', 'gem'\] is too long"):
        default_config(ad={"kind": "adaptive", "of": ["netvlad", "gem"]})
    bad = default_config(ad={"kind": "adaptive", "of": ["netvlad"], "min_k": 5, "max_k": 4})
    with pytest.raises(ConfigError, match=r"descriptors\.ad: max_k \(4\) is less than min_k"):
        resolve_grid(bad)
    chained = default_config(ad={"kind": "adaptive", "of": ["netvlad"]},
                             fused={"kind": "fusion", "of": ["ad", "gem"]})
    with pytest.raises(ConfigError, match=r"descriptors\.fused\.of names 'ad', an adaptive"):
        resolve_grid(chained)
    with pytest.raises(ConfigError, match=r"descriptors\.ad\.of names 'random', a bound"):
        resolve_grid(default_config(ad={"kind": "adaptive", "of": ["random"]}))


def _dataset(tmp_path):
    """The three queries and six database images, as the stages read them."""
    from locbench.formats.dataset import Camera, Dataset, Image

    def image(name, role, x):
        return Image(name, role, f"/{name}.png", "cam", (1.0, 0, 0, 0, -x, 0, 0),
                     ("all",) if role == "query" else ())

    data = Dataset("posed", {"cam": Camera("PINHOLE", 64, 48, (50.0, 50.0, 32.0, 24.0))},
                   [image(name, "mapping", float(i)) for i, name in enumerate(DB)]
                   + [image(name, "query", 0.5) for name in QUERIES], ["all"])
    data.write(tmp_path / "dataset.json")
    return str(tmp_path / "dataset.json")


def test_the_stages_read_the_per_query_k_and_match_fewer_pairs(tmp_path):
    """The plan of the issue: the retrieve stage writes the adaptive ranking from its base
    with the options the rule passes; retrieval_pairs then lists, for the adaptive entry alone,
    only the pairs of each query's top min(k, k_q) (fewer query pairs and fewer Task 2a
    database pairs than the base's), and after its base none at all; Task 1's poses and the
    Task 2 localizer receive min(k, k_q) images; the record file lists k_q per query."""
    import pandas as pd

    from locbench.formats.features_io import iter_pairs, write_pairs
    from locbench.stages import adaptive_k, approximate_poses, retrieval_pairs, retrieve
    from locbench.stages.localization import _localize_every_k
    from locbench.formats.dataset import Dataset
    from locbench.localization.query_results import read_job_poses
    from locbench.wiring.stage_options import stage_options

    config = default_config(ad={"kind": "adaptive", "of": ["netvlad"], "min_k": 2})
    config["retrieval"]["top_k"] = 5
    dataset = _dataset(tmp_path)
    base = str(tmp_path / "netvlad.h5")
    write_retrieval(base, QUERIES, DB, BASE.indices, BASE.scores)
    ranking = str(tmp_path / "ad.h5")
    retrieve(dataset=dataset, ranking=ranking, pairs=str(tmp_path / "ad_pairs.txt"),
             bases=[base], **stage_options("retrieve", config, "posed", descriptor="ad"))
    ranked = read_retrieval(ranking)
    assert ranked.query_k.tolist() == [3, 2, 5]
    assert ranked.indices.tolist() == BASE.indices.tolist()
    assert ranked.attrs["kind"] == "adaptive" and ranked.attrs["of"] == "netvlad"
    # The kapture pairs file lists each query's own top k only: 3 + 2 + 5.
    assert len((tmp_path / "ad_pairs.txt").read_text().splitlines()) == 1 + 10

    write_pairs(tmp_path / "map.txt", [])
    counts = {}
    for name, rankings in (("base", [base]), ("adaptive", [ranking]),
                           ("after", [base, ranking])):
        out = {side: tmp_path / f"{name}-{side}.txt" for side in ("query", "database")}
        retrieval_pairs(map_pairs=str(tmp_path / "map.txt"), rankings=rankings,
                        query_pairs=str(out["query"]), database_pairs=str(out["database"]),
                        query_k=4, local_sfm_k=4)
        counts[name] = tuple(len(list(iter_pairs(out[s]))) for s in ("query", "database"))
    # k = 4: the base 4 + 4 + 4 query pairs; the adaptive 3 + 2 + 4. Database pairs among
    # each query's images, each pair once: the adaptive's 3 + 1 + 6 less (db4, db2), in q0's
    # {4, 2, 0} and q2's {5, 4, 3, 2}; the base's 6 + 6 + 6 less the 5 its top 4s share.
    assert counts["adaptive"][0] == 9 and counts["base"][0] == 12
    assert counts["adaptive"][1] == 9 and counts["base"][1] == 13
    assert counts["after"] == (0, 0)

    files = {name: str(tmp_path / f"task1-{name}.csv") for name in ("poses", "errors",
                                                                    "accuracy")}
    approximate_poses(dataset=dataset, ranking=ranking, descriptor="ad", **files,
                      **{**stage_options("approximate_poses_of_bound", config, "posed"),
                         "ks": [1, 4]})
    poses = pd.read_csv(files["poses"])
    used = poses.set_index(["k", "name"])["retrieved"].str.split(";").map(len)
    assert used.loc[4].tolist() == [3, 2, 4] and used.loc[1].tolist() == [1, 1, 1]

    seen = []

    class Localized:
        def __init__(self, query, retrieved):
            seen.append((query.name, len(retrieved)))

        def to_query_pose(self, subsets, retrieved):
            from locbench.localization.query_results import QueryPose

            return QueryPose(seen[-1][0], subsets, None, None, reason="not localized",
                             n_retrieved=len(retrieved), retrieved=retrieved)

    data = Dataset.read(dataset)
    _localize_every_k("task2b", data, data.queries, ranked, [2, 4], Localized,
                      str(tmp_path / "task2.csv"), "ad", "sift")
    assert seen == [("q0", 2), ("q1", 2), ("q2", 2), ("q0", 3), ("q1", 2), ("q2", 4)]
    assert len(read_job_poses(str(tmp_path / "task2.csv"))) == 2

    table = str(tmp_path / "ad_query_k.csv")
    adaptive_k(dataset=dataset, ranking=ranking, table=table,
               **stage_options("adaptive_k", config))
    record = pd.read_csv(table)
    assert record["k_q"].tolist() == [3, 2, 5]
    assert record["k5"].tolist() == [3, 2, 5] and record["k1"].tolist() == [1, 1, 1]
    np.testing.assert_allclose(record["last_score"], [0.65, 0.2, 0.36], rtol=1e-6)
    with pytest.raises(SystemExit, match="not an adaptive ranking"):
        adaptive_k(dataset=dataset, ranking=base, table=table, ks=[1])
