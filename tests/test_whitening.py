"""Learned parts are fitted on the training split, never on the evaluated database: PCA
whitening fitted on N database vectors is degenerate (every database-to-database cosine becomes
-1/(N-1)), which this test detects on each default dataset and on Strecha."""
import numpy as np
import pytest

from tools.harness import acceptance as wf
from locbench.formats.features_io import read_global_descriptors

# Seconds to minutes a test (workflows, networks, whole scenes): the slow tier (README, Tests).
pytestmark = pytest.mark.slow

SCENES = ("handheld", "driving", "indoor")
WHITENED = ("densevlad", "netvlad")


def cosine_spread(db: np.ndarray) -> tuple[float, float]:
    """(standard deviation of the database-to-database cosines, their largest distance from
    -1/(N-1), the value every one of them takes when the whitening was fitted on them)."""
    cosines = db @ db.T
    off = cosines[~np.eye(len(db), dtype=bool)]
    return float(off.std()), float(np.abs(off + 1.0 / (len(db) - 1)).max())


def database(run, descriptor):
    return read_global_descriptors(run.descriptors_path(descriptor))["mapping"][1].astype(
        np.float64)


@pytest.mark.slow
@pytest.mark.parametrize("scene", SCENES)
@pytest.mark.parametrize("descriptor", WHITENED)
def test_whitening_from_the_training_split_is_not_degenerate(scene, descriptor):
    std, off = cosine_spread(database(wf.scene_run(scene), descriptor))
    assert std > 0.05 and off > 0.2, (scene, descriptor, std, off)


@pytest.mark.slow
@pytest.mark.parametrize("descriptor", WHITENED)
def test_whitening_from_the_training_split_is_not_degenerate_on_strecha(strecha_root,
                                                                        descriptor):
    std, off = cosine_spread(database(wf.strecha_run(str(strecha_root)), descriptor))
    assert std > 0.05 and off > 0.2, (descriptor, std, off)


def test_the_check_detects_a_whitening_fitted_on_the_database(strecha):
    """The degenerate case itself: DenseVLAD's PCA whitening fitted on the database it then
    describes (what every learned part did before the training split)."""
    from locbench.global_descriptors import encode_images, fit_descriptor

    params = {"vocabulary_size": 16, "step": 8, "max_side": 320}
    paths = [im.path for im in strecha.mapping]
    fitted = fit_descriptor("densevlad-mono", params, paths, seed=0)
    std, off = cosine_spread(encode_images("densevlad-mono", params, fitted, paths)
                             .astype(np.float64))
    assert std < 1e-4 and off < 1e-4  # all -1/(N-1): the check above would fail
