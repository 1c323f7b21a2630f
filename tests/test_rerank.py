"""Spatial re-ranking (kind rerank): the re-ordering by hand, the stage over shared match
files, and the configuration's refusals."""
import numpy as np
import pytest

from helpers.configs import default_config as validated_default
from locbench.infra.config import ConfigError, resolve_grid
from locbench.retrieval.postprocess import rerank_by_inliers
from locbench.retrieval.ranking import Retrieval, RetrievalError

DB = [f"db{i}" for i in range(6)]
# Two queries, base lists of five over six images.
BASE = Retrieval(["q0", "q1"], DB, np.array([[4, 2, 0, 5, 1], [0, 1, 2, 3, 4]], np.int32),
                 np.array([[0.9, 0.8, 0.7, 0.6, 0.5], [0.9, 0.8, 0.7, 0.6, 0.5]], np.float32))


def test_rerank_orders_the_candidates_by_inliers_ties_by_the_base_and_keeps_the_rest():
    # q0: candidates 4, 2, 0 with 10, 30, 10 inliers -> 2 (30), then 4 and 0 tied at 10 in the
    # base's order (4 before 0, though 0 is the lower database index); 5 and 1 follow as in
    # the base. q1: all 0 inliers -> the base's order unchanged.
    inliers = np.array([[10, 30, 10], [0, 0, 0]])
    indices, scores = rerank_by_inliers(BASE, inliers, candidates=3)
    assert indices.tolist() == [[2, 4, 0, 5, 1], [0, 1, 2, 3, 4]]
    assert scores.tolist() == [[30, 10, 10, -1, -2], [0, 0, 0, -1, -2]]
    assert np.all(np.diff(scores, axis=1) <= 0)


def test_rerank_of_every_candidate_and_refusals():
    indices, scores = rerank_by_inliers(BASE, np.array([[0, 1, 2, 3, 4], [5, 5, 5, 5, 6]]), 5)
    assert indices.tolist() == [[1, 5, 0, 2, 4], [4, 0, 1, 2, 3]]
    assert scores.shape == (2, 5)
    with pytest.raises(RetrievalError, match="shape"):
        rerank_by_inliers(BASE, np.zeros((2, 2)), 3)
    with pytest.raises(RetrievalError, match=">= 0"):
        rerank_by_inliers(BASE, -np.ones((2, 3)), 3)
    with pytest.raises(RetrievalError, match="candidates"):
        rerank_by_inliers(BASE, np.zeros((2, 0)), 0)


def default_config(**entries):
    config = validated_default(**entries)
    # The default grid's own rerank (netvlad-rerank) would meet every error first.
    config["grid"]["descriptors"].remove("netvlad-rerank")
    return config


def test_rerank_defaults_and_a_sound_entry_is_accepted():
    config = default_config(rr={"kind": "rerank", "of": ["netvlad"], "feature": "sift"})
    entry = config["descriptors"]["rr"]
    assert (entry["candidates"], entry["verification"]) == (20, "ransac")
    assert "lambda" not in entry and "operator" not in entry
    config["grid"]["descriptors"].append("rr")
    resolve_grid(config)


def test_rerank_needs_one_base_and_a_feature():
    with pytest.raises(Exception, match="'feature' is a required property"):
        default_config(rr={"kind": "rerank", "of": ["netvlad"]})
    with pytest.raises(Exception, match=r"\['netvlad', 'gem'\] is too long"):
        default_config(rr={"kind": "rerank", "of": ["netvlad", "gem"], "feature": "sift"})


@pytest.mark.parametrize("entry, grid, message", [
    ({"of": ["delg"]}, None, r"descriptors\.rr\.of names 'delg', which is not defined"),
    ({"of": ["random"]}, None, r"descriptors\.rr\.of names 'random', a bound"),
    ({"feature": "orb"}, None, r"descriptors\.rr\.feature names 'orb', which is not defined"),
    ({"candidates": 21}, None, r"descriptors\.rr\.candidates is 21, more than 20, the grid's "
                               r"largest Task 2 k"),
    ({}, {"tasks": ["task1"]}, r"descriptors\.rr: a rerank counts the matches of its base's "
                               r"Task 2 query pairs"),
    ({"of": ["netvlad-vgg16"]}, None, r"descriptors\.rr\.of names 'netvlad-vgg16', which is "
                                      r"not in grid\.descriptors"),
    ({}, {"descriptors": ["densevlad", "rr", "netvlad"]},
     r"grid\.descriptors lists 'rr' before 'netvlad', the base of the rerank 'rr'"),
])
def test_rerank_config_errors_name_the_entry(entry, grid, message):
    config = default_config(rr={"kind": "rerank", "of": ["netvlad"], "feature": "sift",
                                **entry},
                            **({"netvlad-vgg16": {"kind": "netvlad-vgg16", "weights": "w.pt"}}
                               if entry.get("of") == ["netvlad-vgg16"] else {}))
    config["grid"]["descriptors"].append("rr")
    config["grid"].update(grid or {})
    with pytest.raises(ConfigError, match=message):
        resolve_grid(config)


def test_a_fusion_of_a_rerank_listed_before_its_base_is_refused():
    config = default_config(rr={"kind": "rerank", "of": ["gem"], "feature": "sift"},
                            fused={"kind": "fusion", "of": ["rr", "netvlad"]})
    config["grid"]["descriptors"] = ["densevlad", "fused", "gem", "netvlad"]
    with pytest.raises(ConfigError, match=r"lists 'fused' before 'gem'"):
        resolve_grid(config)


def _scene(tmp_path):
    """A query and three database images (dataset.json), their features, and the query's
    matches in two files, as two query shards of match_retrieval_pairs leave them: db0 with
    40 matches of which 25 verified, db1 with 8 (all verified), db2 with 30 (5 verified)."""
    from locbench.formats.dataset import Camera, Dataset, Image
    from locbench.formats.features_io import (LocalFeatures, build_pair_matches,
                                              write_local_features, write_matches)

    def image(name, role, x):
        return Image(name, role, f"/{name}.png", "cam", (1.0, 0, 0, 0, -x, 0, 0),
                     ("all",) if role == "query" else ())

    data = Dataset("posed", {"cam": Camera("PINHOLE", 64, 48, (50.0, 50.0, 32.0, 24.0))},
                   [image(f"db{i}", "mapping", float(i)) for i in range(3)]
                   + [image("q0", "query", 0.5)], ["all"])
    data.write(tmp_path / "dataset.json")
    rng = np.random.default_rng(0)
    write_local_features(tmp_path / "features.h5", {
        name: LocalFeatures(rng.uniform(0, 48, (50, 2)).astype(np.float32),
                            rng.normal(size=(50, 8)).astype(np.float32),
                            np.ones(50, np.float32)) for name in ["q0", "db0", "db1", "db2"]})
    files = []
    for part, pairs in enumerate([[("q0", "db0"), ("q0", "db1")], [("q0", "db2")]]):
        sizes = {"db0": (40, 25), "db1": (8, 8), "db2": (30, 5)}
        matches = [np.stack([np.arange(sizes[b][0])] * 2, axis=1) for _, b in pairs]
        inlier = [np.arange(sizes[b][0]) < sizes[b][1] for _, b in pairs]
        files.append(str(tmp_path / f"query-{part}.h5"))
        write_matches(files[-1], build_pair_matches(pairs, matches,
                                                    [np.ones(len(m)) for m in matches], inlier))
    return str(tmp_path / "dataset.json"), str(tmp_path / "features.h5"), files


def test_the_retrieve_stage_reranks_from_the_shared_matches(tmp_path):
    from locbench.retrieval.ranking import read_retrieval, write_retrieval
    from locbench.stages import retrieve
    from locbench.wiring.stage_options import stage_options

    dataset, features, matches = _scene(tmp_path)
    base = str(tmp_path / "base.h5")
    write_retrieval(base, ["q0"], ["db0", "db1", "db2"], [[1, 2, 0]], [[0.9, 0.8, 0.7]])

    def run(name, verify_query_pairs, **entry):
        config = default_config(**{name: {"kind": "rerank", "of": ["netvlad"],
                                          "feature": "sift", "candidates": 3, **entry}})
        config["matching"]["verify_query_pairs"] = verify_query_pairs
        options = stage_options("retrieve", config, "posed", descriptor=name)
        assert options["matching"].verify_query_pairs is verify_query_pairs
        retrieve(dataset=dataset, ranking=str(tmp_path / f"{name}.h5"),
                 pairs=str(tmp_path / f"{name}.txt"), bases=[base], matches=matches,
                 features=features, **options)
        return read_retrieval(tmp_path / f"{name}.h5")

    # The shared matches hold the RANSAC inliers (verify_query_pairs): db0 25, db1 8, db2 5.
    verified = run("rr", True)
    assert verified.indices.tolist() == [[0, 1, 2]]
    assert verified.scores.tolist() == [[25, 8, 5]]
    assert verified.attrs["of"] == "netvlad" and verified.attrs["feature"] == "sift"
    # verification none: tentative matches, 40, 30, 8.
    assert run("rr-none", True, verification="none").indices.tolist() == [[0, 2, 1]]
    # Unverified shared matches: the stage runs RANSAC itself. The matches pair random
    # keypoints, so no pair keeps the 15 inliers COLMAP asks for: every count is 0 and the
    # base's order stays.
    computed = run("rr-ransac", False)
    assert computed.indices.tolist() == [[1, 2, 0]] and computed.scores.tolist() == [[0, 0, 0]]
    # Two candidates of three: the third stays after them.
    assert run("rr-2", True, candidates=2).indices.tolist() == [[1, 2, 0]]


def test_the_stage_refuses_a_candidate_its_base_did_not_match(tmp_path):
    from locbench.retrieval.ranking import write_retrieval
    from locbench.stages import retrieve
    from locbench.wiring.stage_options import stage_options

    dataset, features, matches = _scene(tmp_path)
    base = str(tmp_path / "base.h5")
    write_retrieval(base, ["q0"], ["db0", "db1", "db2"], [[1, 2, 0]], [[0.9, 0.8, 0.7]])
    config = default_config(rr={"kind": "rerank", "of": ["netvlad"], "feature": "sift",
                                "candidates": 3})
    with pytest.raises(SystemExit, match=r"rr: the pair \('q0', 'db2'\).*not in its base's"):
        retrieve(dataset=dataset, ranking=str(tmp_path / "rr.h5"),
                 pairs=str(tmp_path / "rr.txt"), bases=[base], matches=matches[:1],
                 features=features, **stage_options("retrieve", config, "posed",
                                                    descriptor="rr"))


def test_a_rerank_after_its_base_adds_no_pair_to_match(tmp_path):
    """Its candidates are within the base's top max-k, which the base's job matched: with the
    base earlier in the grid, retrieval_pairs leaves the rerank no query pair and no database
    pair of its own (its match_retrieval_pairs jobs match nothing), for any K' the
    configuration accepts (here K' = query_k = 3 and K' = 2)."""
    from locbench.formats.features_io import iter_pairs, write_pairs
    from locbench.retrieval.ranking import write_retrieval
    from locbench.stages import retrieval_pairs

    base = tmp_path / "base.h5"
    write_retrieval(base, BASE.query_names, BASE.db_names, BASE.indices, BASE.scores)
    write_pairs(tmp_path / "map.txt", [("db0", "db1")])
    for candidates, inliers in ((3, [[0, 9, 4], [7, 0, 8]]), (2, [[0, 9], [7, 8]])):
        indices, scores = rerank_by_inliers(BASE, np.array(inliers), candidates)
        rr = tmp_path / f"rr{candidates}.h5"
        write_retrieval(rr, BASE.query_names, BASE.db_names, indices, scores)
        out = {side: tmp_path / f"{side}-{candidates}.txt" for side in ("query", "database")}
        retrieval_pairs(map_pairs=str(tmp_path / "map.txt"), rankings=[str(base), str(rr)],
                        query_pairs=str(out["query"]), database_pairs=str(out["database"]),
                        query_k=3, local_sfm_k=3)
        assert list(iter_pairs(out["query"])) == [] and list(iter_pairs(out["database"])) == []
        # Alone (no base before it), the same ranking needs all 2 x 3 query pairs.
        retrieval_pairs(map_pairs=str(tmp_path / "map.txt"), rankings=[str(rr)],
                        query_pairs=str(out["query"]), database_pairs=str(out["database"]),
                        query_k=3, local_sfm_k=3)
        assert len(list(iter_pairs(out["query"]))) == 6
        # ... and its top-3 database pairs: the empty file above is the base's doing.
        assert list(iter_pairs(out["database"]))
