"""Typed options of the library, and the one translation from configuration sections to them.

Every value a user can set lives in ``config/schema.yaml``, which documents it and holds its
only default: the workflow validates the configuration against the schema, which fills the
defaults in, and each ``from_config`` below reads a validated section. The library therefore
never repeats a configurable default; what it keeps as defaults of its own are the
implementation's settings that no configuration exposes (iterations of a solver, say).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any


class OptionsError(ValueError):
    """A configuration section lacks a key its options need; names the section and the key."""


def _from_section(cls, section: Mapping, where: str, extra: Mapping[str, Any]):
    values = {}
    for f in fields(cls):
        if f.name in extra:
            values[f.name] = extra[f.name]
        elif f.name in section:
            values[f.name] = section[f.name]
        else:
            raise OptionsError(f"{where}.{f.name} is missing (config/schema.yaml gives its "
                               "default: validate the configuration against it first)")
    return cls(**values)


class _FromConfig:
    SECTION = ""

    @classmethod
    def from_config(cls, section: Mapping, **extra):
        """The options of a validated configuration section; ``extra`` sets fields that come
        from elsewhere (the global seed, a dataset's own override)."""
        return _from_section(cls, section, cls.SECTION, extra)


def check_known(options: Mapping | None, known, where: str) -> dict:
    """``options`` as a dict, after checking that every key is one of ``known`` (an unknown key
    would be a silent typo)."""
    options = dict(options or {})
    unknown = sorted(set(options) - set(known))
    if unknown:
        raise ValueError(f"{where}: unknown option(s) {unknown}; known: {sorted(known)}")
    return options


@dataclass(frozen=True)
class FrustumOptions(_FromConfig):
    """Pairs by viewing-frustum overlap (map_pairs section, or a dataset's override)."""
    SECTION = "map_pairs"
    far_m: float
    min_radius_m: float | None
    top_n_per_image: int | None


@dataclass(frozen=True)
class TriangulationOptions(_FromConfig):
    """Filters of a triangulation with known poses: the global map, the local models of Task
    2a and the ground-truth model (triangulation section, or a dataset's override)."""
    SECTION = "triangulation"
    min_triangulation_angle_deg: float
    max_reprojection_error_px: float
    ignore_two_view_tracks: bool


@dataclass(frozen=True)
class PoseEstimationOptions(_FromConfig):
    """Registration of a query by PnP + RANSAC (task2a and task2b sections; the global seed)."""
    SECTION = "task2"
    ransac_threshold_px: float
    min_inliers: int
    min_inlier_ratio: float
    ransac_confidence: float
    ransac_max_num_trials: int
    refine: bool
    seed: int


@dataclass(frozen=True)
class LocalModelOptions(_FromConfig):
    """What Task 2a asks of a local model (task2a section)."""
    SECTION = "task2a"
    min_model_points: int
    min_images_in_model: int
    triangulator: str


@dataclass(frozen=True)
class MatchingOptions(_FromConfig):
    """Mutual nearest-neighbour matching and the verification of database pairs (matching)."""
    SECTION = "matching"
    ratio: float | None
    max_sampson_error_px: float
    batch_size: int
    verify_query_pairs: bool
    query_ransac_threshold_px: float
    query_min_inliers: int


@dataclass(frozen=True)
class LightGlueOptions(_FromConfig):
    """LightGlue's options (matching.lightglue)."""
    SECTION = "matching.lightglue"
    depth_confidence: float
    width_confidence: float
    filter_threshold: float

    @classmethod
    def of_matcher(cls, matching: Mapping, matcher: str) -> "LightGlueOptions | None":
        """The options when a feature's matcher (``matching.matchers``) is LightGlue, else None
        (mutual nearest neighbours): what every matching rule hands its stage."""
        return cls.from_config(matching["lightglue"]) if matcher == "lightglue" else None


@dataclass(frozen=True)
class RetrievalOptions(_FromConfig):
    SECTION = "retrieval"
    top_k: int
    chunk_size: int


@dataclass(frozen=True)
class PoseRelevanceOptions(_FromConfig):
    SECTION = "relevance"
    max_distance_m: float
    max_angle_deg: float
    angle: str


@dataclass(frozen=True)
class BootstrapOptions(_FromConfig):
    """Bootstrap confidence intervals over queries (correlation section; the global seed)."""
    SECTION = "correlation"
    bootstrap: int
    confidence: float
    seed: int


@dataclass(frozen=True)
class SyntheticSceneOptions(_FromConfig):
    """A synthetic scene to generate (a dataset entry of format synthetic)."""
    SECTION = "datasets.<synthetic scene>"
    scene: str
    seed: int
    n_mapping: int
    n_query: int
    width: int
    height: int
    layout: dict


@dataclass(frozen=True)
class SubmissionNaming(_FromConfig):
    """How the visuallocalization.net submission names a query (a dataset entry)."""
    SECTION = "datasets.<dataset>"
    submission_prefix: str
    submission_basename: bool
    submission_components: int | None


@dataclass(frozen=True)
class DescriptorSpec:
    """A global descriptor entry: its name, kind, the kind's parameters and its seed."""
    name: str
    kind: str
    params: dict
    seed: int

    @classmethod
    def from_config(cls, name: str, entry: Mapping, seed: int) -> "DescriptorSpec":
        """``entry`` is a descriptors entry (``seed`` there overrides the global ``seed``)."""
        params = {key: value for key, value in entry.items() if key not in ("kind", "seed")}
        return cls(name, entry["kind"], params, int(entry.get("seed", seed)))


@dataclass(frozen=True)
class FeatureSpec:
    """A local feature entry: its name, kind and the kind's parameters."""
    name: str
    kind: str
    params: dict

    @classmethod
    def from_config(cls, name: str, entry: Mapping) -> "FeatureSpec":
        return cls(name, entry["kind"], {k: v for k, v in entry.items() if k != "kind"})


def thresholds_from_config(section: Mapping) -> list[tuple[float, float]]:
    """The (metres, degrees) accuracy thresholds of the evaluation section."""
    return [(float(m), float(d)) for m, d in section["thresholds"]]
