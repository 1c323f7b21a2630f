"""Acceptance of issue 3 (retrieval and its ground truth), as `snakemake all` computes them.

Strecha (three scenes pooled into one database): the covisibility oracle is perfect at R@1, DenseVLAD
finds a pose-relevant image in its top 5 for nearly every query, and the seeded random ranking
is far below. Run with ``-s`` to see every descriptor's P@k and R@k under both relevance
definitions. Synthetic scenes: the covisibility that the workflow would derive from a
known-pose triangulation (its path for real data) against the generator's exact visibility
(its path for synthetic scenes).
"""
import numpy as np
import pytest

from tools.harness import acceptance as wf

# Seconds to minutes a test (workflows, networks, whole scenes): the slow tier (README, Tests).
pytestmark = pytest.mark.slow

STRECHA_DESCRIPTORS = ("densevlad", "densevlad-mono", "gem", "netvlad", "oracle", "random")


@pytest.fixture(scope="module")
def strecha_run(strecha_root):
    return wf.strecha_run(str(strecha_root))


def metric(rows, relevance, k, name, subset="all"):
    (row,) = [r for r in rows if r["relevance"] == relevance and r["k"] == k
              and r["subset"] == subset]
    return row[name]


def test_strecha_oracle_is_perfect_under_its_relevance(strecha_run):
    """The default oracle ranks by covisibility: it bounds covisibility P@k and R@k."""
    rows = strecha_run.retrieval_metrics("oracle")
    assert metric(rows, "covisibility", 1, "R@k") == 1.0
    assert metric(rows, "covisibility", 1, "P@k") == 1.0
    assert {r["n_queries"] for r in rows if r["relevance"] == "covisibility"} == {11}


def test_strecha_densevlad_recall_at_five(strecha_run):
    rows = strecha_run.retrieval_metrics("densevlad")
    assert metric(rows, "pose", 5, "R@k") >= 0.9


def test_strecha_random_is_far_below(strecha_run):
    random = strecha_run.retrieval_metrics("random")
    densevlad = strecha_run.retrieval_metrics("densevlad")
    assert metric(random, "pose", 1, "R@k") < 0.6
    assert metric(random, "pose", 5, "P@k") <= 0.5 * metric(densevlad, "pose", 5, "P@k")


def test_strecha_metrics_table(strecha_run):
    """Every descriptor of the default grid on Strecha, both relevance definitions."""
    header = f"{'descriptor':<15s} {'relevance':<13s} " + " ".join(
        f"{m + '@' + str(k):>6s}" for m in ("P", "R") for k in wf.RETRIEVAL_KS)
    lines = ["Strecha retrieval (11 queries, 35 database images, three scenes pooled)", header]
    for descriptor in STRECHA_DESCRIPTORS:
        rows = strecha_run.retrieval_metrics(descriptor)
        for relevance in ("covisibility", "pose"):
            values = [metric(rows, relevance, k, f"{m}@k") for m in ("P", "R")
                      for k in wf.RETRIEVAL_KS]
            lines.append(f"{descriptor:<15s} {relevance:<13s} "
                         + " ".join(f"{v:6.3f}" for v in values))
            recall = values[len(wf.RETRIEVAL_KS):]
            assert all(0.0 <= v <= 1.0 for v in values), (descriptor, relevance, values)
            assert recall == sorted(recall), (descriptor, relevance, recall)
    relevant = {kind: strecha_run.relevance(kind).relevant.sum(1)
                for kind in ("covisibility", "pose")}
    lines.append("relevant database images per query: " + ", ".join(
        f"{kind} {v.min()}-{v.max()} (mean {v.mean():.1f})" for kind, v in relevant.items()))
    _, stats = strecha_run.model("groundtruth")
    lines.append(f"covisibility from the known-pose model of all 46 images: {stats}")
    print("\n" + "\n".join(lines))
    # Relevance never crosses scenes (they are 1 km apart): every relevant pair shares a scene.
    ds = strecha_run.dataset
    for kind in ("covisibility", "pose"):
        r = strecha_run.relevance(kind)
        for qi, q in enumerate(r.query_names):
            scenes = {r.db_names[j].split("/")[0] for j in np.flatnonzero(r.relevant[qi])}
            assert scenes == {q.split("/")[0]}, (kind, q, scenes)
    assert stats["num_images_registered"] == len(ds.images)


# The generator's observation limits (synthetic.OBSERVATION_INCIDENCE and OBSERVATION_RANGE)
# are what this test calibrated: they stand for where SIFT matches. Measured on wf.SCENES:
# agreement 0.961 (handheld, three closed squares), 0.988 (driving, a winding street), 0.960
# (indoor). On a nearly straight street SIFT matched its far end 100 m ahead from everywhere:
# the known-pose model made a query covisible with 31 of 40 database images, and no range limit
# of the exact visibility came above 0.59.
@pytest.mark.parametrize("kind", ["handheld", "driving", "indoor"])
def test_known_pose_covisibility_agrees_with_exact_visibility(kind):
    run = wf.scene_run(kind)
    exact = run.relevance("covisibility", "exact")
    model = run.relevance("covisibility", "model")
    assert exact.query_names == model.query_names and exact.db_names == model.db_names
    agreement = float((exact.relevant == model.relevant).mean())
    _, stats = run.model("groundtruth")
    print(f"\n{run.name}: covisibility agreement {agreement:.3f} over "
          f"{exact.relevant.size} (query, database) pairs; relevant per query exact "
          f"{exact.relevant.sum(1).mean():.1f}, known-pose model {model.relevant.sum(1).mean():.1f}"
          f"; only exact {int((exact.relevant & ~model.relevant).sum())}, only model "
          f"{int((model.relevant & ~exact.relevant).sum())}; model {stats['num_points']} points")
    assert agreement >= 0.95


@pytest.mark.parametrize("kind", ["handheld", "driving", "indoor"])
def test_known_pose_covisibility_finds_only_real_covisibility(kind):
    """What the known-pose triangulation makes covisible is covisible: the two images see a
    common surface point by the generator's visibility test without its range limit (and with
    incidence up to 90 degrees). The disagreement above is the range, not spurious points."""
    from locbench.retrieval.relevance import covisibility_relevance

    run = wf.scene_run(kind)
    model = run.relevance("covisibility", "model")
    visible = wf.visible_points_of(run, max_range=np.inf, max_incidence=90.0)
    ds = run.dataset
    unlimited, _ = covisibility_relevance([visible[q.name] for q in ds.queries],
                                          [visible[d.name] for d in ds.mapping])
    spurious = model.relevant & ~unlimited
    agreement = float((unlimited == model.relevant).mean())
    print(f"\n{run.name}: {int(spurious.sum())} of {int(model.relevant.sum())} model-covisible "
          f"pairs see no common point; agreement with unlimited-range visibility {agreement:.3f}")
    assert spurious.sum() <= 0.01 * spurious.size
