"""Both objectives decrease on their training scene; on a held-out scene of another seed the
kept model is never worse than the start, and the localization objective falls there.

At this scale (a 60 + 40 image handheld training scene of 320 x 240, a 40 + 40 image held-out
scene; 16 clusters, 32 dimensions, 8 epochs). Held-out R@5 must not collapse; no ranking gain
is claimed at this scale. On the default split, ``tools/training_sweep.py`` measures the
held-out scene's R@k and Task 1.
"""
from __future__ import annotations

import numpy as np
import pytest
import torch
from locbench.formats.kapture import read_kapture_dataset
from locbench.synthetic import generate_scene
from locbench.global_descriptors.training import (read_observations, resolve, train_descriptor,
                                                  training_set)
from tools.harness.training_check import retrieval_report
from locbench.global_descriptors.training.features import stack
from locbench.global_descriptors.training.head import initial_head
from locbench.global_descriptors.training.train import _evaluate

# Seconds to minutes a test (workflows, networks, whole scenes): the slow tier (README, Tests).
pytestmark = pytest.mark.slow

PARAMS = {"max_side": 320, "clusters": 16, "dim": 32, "epochs": 8}


@pytest.fixture(autouse=True)
def one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    root = tmp_path_factory.mktemp("heldout")
    generate_scene("handheld", root / "train", seed=31, n_mapping=60, n_query=40, width=320,
                   height=240)
    generate_scene("handheld", root / "heldout", seed=32, n_mapping=40, n_query=40, width=320,
                   height=240)
    out = {}
    for name in ("train", "heldout"):
        ds = read_kapture_dataset(name, root / name)
        out[name] = training_set(ds, read_observations(root / name),
                                 dict(PARAMS, objective="localization"))
        out[name + "_dataset"] = ds
        out[name + "_observed"] = read_observations(root / name)
    return out


def _descriptors(head, ts, names):
    with torch.no_grad():
        x, mask = stack(ts.features.subset(names, "held-out").locals)
        return head(x, mask).numpy().astype(np.float64)


@pytest.mark.slow
@pytest.mark.parametrize("objective, max_ratio", [("place-recognition", 1.0),
                                                  ("localization", 0.8)])
def test_objective_falls_on_the_training_and_on_a_held_out_scene(scenes, objective, max_ratio):
    """The held-out scene takes no gradient step (its images join the start's fit, as in the
    workflow); the kept epoch is the one of its lowest objective, so the kept model is never
    worse than the start there. Measured: the place-recognition objective falls on the
    training scene but not on the held-out one (1.000 at the start, 1.019 after 8 epochs
    without selection), the localization one falls on both (to 0.74 of the start on the
    held-out scene)."""
    params = dict(PARAMS, objective=objective)
    p = resolve(params)
    train, heldout = scenes["train"], scenes["heldout"]
    model = train_descriptor([train, heldout], params, seed=0, heldout=["heldout"])
    losses = [h["loss"] for h in model.history]
    assert losses[-1] < 0.8 * losses[0], losses
    held = [h["heldout_loss"] for h in model.history]
    kept = model.meta["selected_epoch"]
    assert held[kept] == min(held) and held[kept] <= max_ratio * held[0], held
    untrained = initial_head(train.features.locals + heldout.features.locals, p["clusters"],
                             p["dim"], 0, p["max_training_descriptors"],
                             p["kmeans_iterations"], p["whiten_regularization"], "untrained")

    def held_out(head):
        return _evaluate(head, [stack(heldout.features.locals)], [heldout], objective, p)["loss"]

    assert held_out(untrained) == pytest.approx(held[0], rel=1e-5)
    assert held_out(model.head()) == pytest.approx(held[kept], rel=1e-5)
    # The ranking of the held-out queries must not collapse (no gain is claimed here).
    ds = scenes["heldout_dataset"]
    db, qs = [d.name for d in ds.mapping], [q.name for q in ds.queries]
    report = {name: retrieval_report(ds, _descriptors(h, heldout, db),
                                     _descriptors(h, heldout, qs), scenes["heldout_observed"])
              for name, h in (("untrained", untrained), ("trained", model.head()))}
    for key in ("R@5 pose", "R@5 covisibility"):
        assert report["trained"][key] >= report["untrained"][key] - 0.1, report
