"""The worst-query gallery: selection, page content on real Strecha images, and the page
loaded in a real headless Chromium (moved away from everything it was written beside).

Rankings come from the library's ranking rule (``retrieval.rank_scores``) over the real
camera poses: "closest" ranks by camera distance, "shuffled" by seeded random scores;
relevance is the paper's pose definition (``relevance.dataset_pose_relevance``).
"""
from __future__ import annotations

import base64
import dataclasses
import html
import json
import os
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest
from helpers.analysis import LOW, cell_of, errors_frame

from locbench.analysis.gallery import (INDEX_NAME, IRRELEVANT_COLOUR, QUERY_PX, RELEVANT_COLOUR,
                                       THUMB_PX, GalleryError, companion_cells, gallery_page,
                                       page_name, worst_queries, write_gallery)
from locbench.analysis.predictiveness import query_set_from_dataset
from locbench.retrieval.relevance import dataset_pose_relevance
from locbench.retrieval.ranking import random_scores, rank_scores

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                  "--no-first-run", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync"]
K = 3
N_WORST = 6


# ----------------------------------------------------------------------------- selection

def _errors(rows):
    """rows: (query, has_gt, localized, position, rotation)."""
    return pd.DataFrame([{"query": q, "has_ground_truth": gt, "localized": loc,
                          "position_error_m": pos, "rotation_error_deg": rot}
                         for q, gt, loc, pos, rot in rows])


def test_worst_queries_failures_first_then_largest_error():
    inf, nan = float("inf"), float("nan")
    errors = _errors([("q-ok", True, True, 0.1, 1.0),
                      ("q-far", True, True, 12.0, 3.0),
                      ("q-failed-b", True, False, inf, inf),
                      ("q-nogt", False, True, nan, nan),   # no ground truth: never shown
                      ("q-mid", True, True, 2.0, 40.0),
                      ("q-failed-a", True, False, inf, inf),
                      ("q-far-turned", True, True, 12.0, 9.0)])
    assert worst_queries(errors, 10) == ["q-failed-a", "q-failed-b", "q-far-turned", "q-far",
                                         "q-mid", "q-ok"]
    assert worst_queries(errors, 3) == ["q-failed-a", "q-failed-b", "q-far-turned"]
    assert worst_queries(errors, 0) == []
    # csv spelling of the booleans ("True" / "False") works the same
    assert worst_queries(errors.astype({"localized": str, "has_ground_truth": str}), 2) == \
        ["q-failed-a", "q-failed-b"]
    with pytest.raises(GalleryError, match="missing column 'position_error_m'"):
        worst_queries(errors.drop(columns=["position_error_m"]), 2)
    bad = _errors([("q", True, True, nan, 1.0)])
    with pytest.raises(GalleryError, match="localized query 'q' has no finite position_error_m"):
        worst_queries(bad, 1)


def test_companions_are_the_same_descriptor_at_the_closest_k():
    errors = errors_frame(["q"], [[0, 0, 0]], [(0.1, 0.1, "")])
    cells = ([cell_of("d", "task1", "netvlad", m, k, errors) for m in ("ewb", "csi")
              for k in (1, 5, 10, 20)]
             + [cell_of("d", t, "netvlad", "sift", k, errors) for t in ("task2a", "task2b")
                for k in (5, 20)]
             + [cell_of("d", "task2b", "gem", "sift", 10, errors)])
    page = next(r for r in cells if r.task == "task2b" and r.k == 20)
    shown = companion_cells(page, cells)
    assert shown[0] is page
    assert [(r.task, r.method, r.feature, r.k) for r in shown[1:]] == [
        ("task1", "csi", "none", 20), ("task1", "ewb", "none", 20),
        ("task2a", "local-sfm", "sift", 20)]
    page = next(r for r in cells if r.task == "task2a" and r.k == 5)
    # k = 5 exists for Task 1; Task 2b's closest is 5 too. gem is another descriptor.
    assert [(r.task, r.k) for r in companion_cells(page, cells)] == [
        ("task2a", 5), ("task1", 5), ("task1", 5), ("task2b", 5)]
    ten = cell_of("d", "task2b", "netvlad", "sift", 12, errors)
    # 10 and 20 are not both present for task1 at distance 2 / 8: 10 wins; ties go to the smaller k
    assert {r.k for r in companion_cells(ten, cells) if r.task == "task1"} == {10}


# ----------------------------------------------------------------------------- real pages

@pytest.fixture(scope="module")
def gallery_inputs(strecha):
    relevant, extra = dataset_pose_relevance(strecha, 25.0, 45.0)
    distance = extra["distance_m"].astype(np.float64)
    rankings = {"closest": rank_scores(-distance, 10)[0],
                "shuffled": rank_scores(random_scores(*distance.shape, seed=3), 10)[0]}
    qs = query_set_from_dataset(strecha, {"pose": relevant}, rankings)
    names = qs.query_names
    rng = np.random.default_rng(0)
    cells = []
    for descriptor in rankings:
        for task, variant in (("task1", "ewb"), ("task2b", "sift")):
            outcomes = []
            for i in range(len(names)):
                if task == "task2b" and i % 4 == 1:
                    outcomes.append((None, None, ("too few inliers", "pnp failed")[i % 2]))
                else:
                    outcomes.append((float(rng.choice([0.05, 0.8, 3.0, 40.0])), 1.0, ""))
            cells.append(cell_of("strecha", task, descriptor, variant, K,
                                 errors_frame(names, qs.query_centers, outcomes)))
    return qs, cells


class _Page(HTMLParser):
    def __init__(self):
        super().__init__()
        self.images, self.items, self.links, self.causes = [], [], [], 0
        self._in_cause = False

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "img":
            self.images.append(attrs)
        if tag == "li" and "data-relevant" in attrs:
            self.items.append(attrs)
        if tag == "a":
            self.links.append(attrs["href"])
        for key in ("src", "href"):
            if key in attrs and tag not in ("img", "a"):
                raise AssertionError(f"<{tag} {key}=...> references another file")
        if tag == "span" and attrs.get("class") == "cause":
            self.causes += 1


def _parse(path: Path) -> _Page:
    page = _Page()
    page.feed(path.read_text(encoding="utf-8"))
    return page


def test_pages_show_the_worst_queries_with_marked_retrievals(gallery_inputs, tmp_path):
    qs, cells = gallery_inputs
    paths = write_gallery(tmp_path, qs, cells, n=N_WORST, threshold=LOW, relevance="pose")
    assert [p.name for p in paths] == [page_name(r) for r in sorted(
        cells, key=lambda r: (r.task, r.method, r.feature, r.descriptor, r.k))] + [INDEX_NAME]
    assert not list(tmp_path.glob(".*.part"))  # written through atomic_path
    index = _parse(tmp_path / INDEX_NAME)
    assert sorted(index.links) == sorted(p.name for p in paths[:-1])
    for cell in cells:
        path = tmp_path / page_name(cell)
        page = _parse(path)
        text = path.read_text(encoding="utf-8")
        worst = worst_queries(cell.errors, N_WORST)
        assert len(page.images) == len(worst) * (1 + K)
        for image in page.images:
            assert image["src"].startswith("data:image/jpeg;base64,") and image["alt"]
            pixels = cv2.imdecode(np.frombuffer(base64.b64decode(image["src"].split(",", 1)[1]),
                                                np.uint8), cv2.IMREAD_COLOR)
            assert pixels is not None and pixels.std() > 10  # a real photograph, not a blank
            assert (int(image["width"]), int(image["height"])) == (pixels.shape[1], pixels.shape[0])
        ranking = qs.rankings[cell.descriptor]
        expected_marks = [int(qs.relevance["pose"][qs.query_names.index(q), db])
                          for q in worst for db in ranking[qs.query_names.index(q), :K]]
        assert [int(item["data-relevant"]) for item in page.items] == expected_marks
        retrieved_alts = [im["alt"] for im in page.images if im["alt"].startswith("rank ")]
        assert [", relevant (pose)" in a for a in retrieved_alts] == [bool(m) for m in expected_marks]
        assert text.count("\u2713 relevant") == sum(expected_marks)
        assert text.count("\u2717 not relevant") == len(expected_marks) - sum(expected_marks)
        # the failures come first, each with its cause; Task 1 never fails to give a pose
        within = cell.within(qs.query_names, LOW)
        lost = [q for q in worst if within[qs.query_names.index(q)] == 0]
        assert page.causes == len(lost)
        headings = re.findall(r"<h2>(\d+)\. ([^<]+)", text)
        assert [name.strip() for _, name in headings] == worst
        if cell.task == "task2b":
            assert "failed: too few inliers" in text or "failed: pnp failed" in text
        # every query shows the outcome of both tasks (the cell's own row first)
        assert text.count('<tr class="this-run">') == len(worst)
        assert text.count("<td>Task 1 (ewb)</td>") == len(worst)
        assert text.count("<td>Task 2b (sift)</td>") == len(worst)
    again = tmp_path / "again"
    write_gallery(again, qs, cells, n=N_WORST, threshold=LOW, relevance="pose")
    for path in paths:
        assert (again / path.name).read_bytes() == path.read_bytes()  # byte-reproducible


def test_thumbnail_size_and_missing_images(gallery_inputs, tmp_path):
    qs, cells = gallery_inputs
    text = gallery_page(qs, cells[-1], n=1, threshold=LOW, relevance="pose", thumb_px=64,
                        query_px=96)
    sizes = [tuple(map(int, m)) for m in re.findall(r'width="(\d+)" height="(\d+)"', text)]
    # Strecha images are 768 x 512: the query scaled to 96 x 64, retrieved ones to 64 x 43
    assert sizes == [(96, 64)] + [(64, 43)] * K
    cell = cells[-1]
    first = qs.query_names.index(worst_queries(cell.errors, 1)[0])
    missing = qs.db_names[qs.rankings[cell.descriptor][first, 0]]
    broken = dataclasses.replace(qs, image_paths={**qs.image_paths,
                                                  missing: str(tmp_path / "gone.jpg")})
    with pytest.raises(GalleryError, match=r"gone\.jpg: image file of database image .* is missing"):
        gallery_page(broken, cell, n=1, threshold=LOW, relevance="pose")


# ----------------------------------------------------------------------------- browser

def require_chromium() -> Path:
    if not CHROMIUM.exists():
        message = (f"{CHROMIUM} is missing: the gallery is checked in a real browser "
                   "(apt-get install -y chromium)")
        if os.environ.get("CI"):  # .ci/run installs it
            pytest.fail(message)
        pytest.skip(message)
    return CHROMIUM


# Appended to a copy of the page: after load, what the browser made of it.
PROBE = """<script>
window.addEventListener("load", () => {
  const images = Array.from(document.images);
  const items = Array.from(document.querySelectorAll("ol.retrieved li")).map((li) => {
    const img = li.querySelector("img"), mark = li.querySelector(".mark");
    const box = mark.getBoundingClientRect();
    return {relevant: li.dataset.relevant, border: getComputedStyle(img).borderTopColor,
            borderWidth: getComputedStyle(img).borderTopWidth,
            mark: getComputedStyle(mark).backgroundColor, text: mark.textContent,
            shown: box.width > 0 && box.height > 0, alt: img.alt};
  });
  const probe = document.createElement("pre");
  probe.id = "probe";
  probe.textContent = JSON.stringify({
    images: images.length,
    decoded: images.filter((im) => im.complete && im.naturalWidth > 0).length,
    widths: images.map((im) => im.naturalWidth), items: items});
  document.body.appendChild(probe);
});
</script>
"""


def _rgb(colour: str) -> str:
    r, g, b = (int(colour[i:i + 2], 16) for i in (1, 3, 5))
    return f"rgb({r}, {g}, {b})"


@pytest.mark.slow
def test_page_renders_in_headless_chromium(gallery_inputs, tmp_path):
    chromium = require_chromium()
    qs, cells = gallery_inputs
    cell = next(r for r in cells if r.task == "task2b" and r.descriptor == "shuffled")
    written = write_gallery(tmp_path / "results", qs, cells, pages=[cell], n=N_WORST,
                            threshold=LOW, relevance="pose")
    # Moved alone into a new folder: the page must not need anything beside it.
    moved = tmp_path / "moved" / "page.html"
    moved.parent.mkdir()
    page = written[0].read_text(encoding="utf-8")
    moved.write_text(page.replace("</body>", PROBE + "</body>"), encoding="utf-8")
    shutil.rmtree(tmp_path / "results")
    profile = tmp_path / "profile"
    profile.mkdir()
    result = subprocess.run(
        [str(chromium), *CHROMIUM_FLAGS, f"--user-data-dir={profile}",
         "--virtual-time-budget=10000", "--dump-dom", moved.as_uri()],
        check=False, capture_output=True, text=True, timeout=180)
    assert result.returncode == 0, result.stderr[-2000:]
    found = re.search(r'<pre id="probe">(.*?)</pre>', result.stdout, re.DOTALL)
    assert found, f"no probe output in the dumped DOM: {result.stderr[-2000:]}"
    probe = json.loads(html.unescape(found.group(1)))
    worst = worst_queries(cell.errors, N_WORST)
    assert probe["images"] == len(worst) * (1 + K)
    assert probe["decoded"] == probe["images"]  # every thumbnail decoded from its data URI
    assert all(0 < w <= max(THUMB_PX, QUERY_PX) for w in probe["widths"])
    relevant = [int(qs.relevance["pose"][qs.query_names.index(q), db])
                for q in worst for db in qs.rankings[cell.descriptor][qs.query_names.index(q), :K]]
    assert [int(item["relevant"]) for item in probe["items"]] == relevant
    assert 0 < sum(relevant) < len(relevant)  # both kinds of mark are on the page
    for item in probe["items"]:
        colour = _rgb(RELEVANT_COLOUR if item["relevant"] == "1" else IRRELEVANT_COLOUR)
        assert item["border"] == colour and item["mark"] == colour
        assert item["borderWidth"] == "4px" and item["shown"]
        assert item["text"] == ("\u2713 relevant" if item["relevant"] == "1" else "\u2717 not relevant")
        assert item["alt"].endswith(", relevant (pose)" if item["relevant"] == "1"
                                    else ", not relevant (pose)")
