"""Acceptance of issue 5 (Tasks 1, 2a and 2b), as `snakemake all` runs them.

Strecha with DenseVLAD and SIFT at k = 5: Task 2b localizes at least 9 of the 11 queries
within (0.25 m, 2 deg); ``-s`` prints every task's accuracy there. The synthetic squares and
street: the pose oracle's top 5 localize at least 90% of the day queries in Tasks 2a and 2b, a
random top 5 far fewer. Every cell writes exactly one row per query (query_results.write_job,
read back).
"""
import pytest

from tools.harness import acceptance as wf

# Seconds to minutes a test (workflows, networks, whole scenes): the slow tier (README, Tests).
pytestmark = pytest.mark.slow

K = 5
HIGH = (0.25, 2.0)
# The scenes of the oracle / random comparison: those with day queries. (Indoor has none, and
# its queries look in any direction, so the pose oracle, position first at 1 cm per degree,
# hands them nearby images that look elsewhere: it localizes 1 of 10 there.)
DAY_SCENES = ("handheld", "driving")


@pytest.fixture(scope="module")
def strecha_run(strecha_root):
    return wf.strecha_run(str(strecha_root))


def test_strecha_task2b_densevlad(strecha_run):
    outputs = strecha_run.localize("task2b", "densevlad", K)
    wf.check_one_row_per_query(strecha_run, outputs)
    _, localized, n = wf.accuracy_of(outputs, "all", HIGH)
    assert n == 11
    assert localized >= 9


def test_strecha_every_task(strecha_run):
    """Task 1 (EWB, BDI, CSI at k = 1 and 5), Task 2a and Task 2b (k = 5) with DenseVLAD."""
    cells = [(f"task1 {method} k={k}", strecha_run.approximate("densevlad", method, k))
             for method in ("ewb", "bdi", "csi") for k in (1, K)]
    cells += [(f"{task} sift k={K}", strecha_run.localize(task, "densevlad", K))
              for task in ("task2a", "task2b")]
    thresholds = wf.thresholds()
    lines = ["Strecha, DenseVLAD: queries (of 11) within "
             + ", ".join(f"({m} m, {d} deg)" for m, d in thresholds)]
    for label, outputs in cells:
        wf.check_one_row_per_query(strecha_run, outputs)
        counts = [wf.accuracy_of(outputs, "all", t)[1] for t in thresholds]
        poses, _, _ = wf.read_outputs(outputs)
        failures = sorted({p.reason for p in poses if not p.localized})
        lines.append(f"  {label:<18s} " + "  ".join(f"{c:2d}" for c in counts)
                     + (f"   failures: {failures}" if failures else ""))
    print("\n" + "\n".join(lines))
    # Pose approximation cannot be more precise than registering the query in a map.
    task2b = wf.accuracy_of(cells[-1][1], "all", HIGH)[1]
    assert task2b >= max(wf.accuracy_of(o, "all", HIGH)[1] for _, o in cells[:6])


def synthetic_accuracy(scene, descriptor, task):
    run = wf.scene_run(scene)
    outputs = run.localize(task, descriptor, K)
    wf.check_one_row_per_query(run, outputs)
    return wf.accuracy_of(outputs, "day", HIGH)


@pytest.mark.parametrize("scene", DAY_SCENES)
@pytest.mark.parametrize("task", ["task2a", "task2b"])
def test_synthetic_oracle_localizes_day_queries(task, scene):
    accuracy, localized, n = synthetic_accuracy(scene, "oracle", task)
    print(f"\n{wf.scene_run(scene).name} {task} oracle k={K}: {localized} of {n} day queries "
          f"within {HIGH}")
    assert n >= 10
    assert accuracy >= 0.9


# Measured (10 day queries each): the three closed squares (60 database images) oracle Task 2a
# 9/10, Task 2b 10/10, random 1/10, 5/10; the 300 m winding street (80 database images) oracle
# 10/10, 10/10, random 1/10, 5/10. (In one open square, 27% of the database images alone
# localized a day query in Task 2b and a random top 5 localized 7/10; on a straight 150 m
# street, 9/10.)
@pytest.mark.parametrize("scene", DAY_SCENES)
@pytest.mark.parametrize("task", ["task2a", "task2b"])
def test_synthetic_random_is_far_below_the_oracle(task, scene):
    oracle, _, n = synthetic_accuracy(scene, "oracle", task)
    random, localized, _ = synthetic_accuracy(scene, "random", task)
    print(f"\n{wf.scene_run(scene).name} {task} random k={K}: {localized} of {n} day queries "
          f"within {HIGH} (oracle {oracle:.2f})")
    assert random <= oracle - 0.5


def test_synthetic_runs_of_every_kind():
    """Oracle and random on every scene kind, per subset (printed); one row per query each."""
    lines = [f"Tasks 2a / 2b at k={K}, queries within {HIGH} per subset"]
    for kind in ("handheld", "driving", "indoor"):
        run = wf.scene_run(kind)
        for descriptor in ("oracle", "random"):
            for task in ("task2a", "task2b"):
                outputs = run.localize(task, descriptor, K)
                wf.check_one_row_per_query(run, outputs)
                parts = []
                for subset in run.dataset.subsets:
                    _, localized, n = wf.accuracy_of(outputs, subset, HIGH)
                    parts.append(f"{subset} {localized}/{n}")
                lines.append(f"  {run.name:<36s} {descriptor:<7s} {task}: " + ", ".join(parts))
    print("\n" + "\n".join(lines))
