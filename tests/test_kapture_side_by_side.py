"""tools/perf/kapture_side_by_side.py: its arguments, its plan, and its refusal when a tool or
the sample is missing (the timings themselves are the script's, never a test's)."""
import pytest

from tools.perf import kapture_side_by_side as sbs


def test_defaults_and_bad_counts(capsys):
    args = sbs.parse_args([])
    assert (args.runs, args.cores, args.dry_run) == (5, 2, False)
    assert args.sample == "datasets/virtual_gallery_tutorial"
    for bad in (["--runs", "0"], ["--cores", "0"]):
        with pytest.raises(SystemExit):
            sbs.parse_args(bad)
        assert "must be >= 1" in capsys.readouterr().err


def fake_sample(root):
    for part in sbs.SAMPLE_PARTS:
        (root / part).parent.mkdir(parents=True, exist_ok=True)
        (root / part).write_text("# kapture\n")
    images = root / "mapping" / "sensors" / "records_data"
    images.mkdir(parents=True, exist_ok=True)
    return images / "a.jpg"


def test_refuses_naming_everything_missing(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    code = sbs.main(["--sample", str(tmp_path / "nowhere"), "--kapture-bin", str(tmp_path),
                     "--colmap", "no-colmap", "--snakemake", "no-snakemake",
                     "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2
    assert "cannot measure; missing" in err
    for name in ("kapture_pipeline_mapping.py", "kapture_pipeline_image_retrieval_benchmark.py",
                 "COLMAP", "apt-get install colmap", "snakemake", "virtual_gallery_tutorial"):
        assert name in err
    assert not (tmp_path / "out").exists()  # nothing written


def test_a_git_lfs_pointer_is_not_a_sample(tmp_path):
    image = fake_sample(tmp_path)
    image.write_text("version https://git-lfs.github.com/spec/v1\noid sha256:0\nsize 1\n")
    problems = sbs.sample_problems(tmp_path)
    assert len(problems) == 1 and "Git LFS pointer" in problems[0]
    image.write_bytes(b"\xff\xd8\xff\xe0" + bytes(16))
    assert sbs.sample_problems(tmp_path) == []


def test_dry_run_prints_both_pipelines_and_exits_0(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    assert sbs.main(["--dry-run", "--sample", str(tmp_path), "--runs", "3"]) == 0
    out = capsys.readouterr().out
    assert "3 runs of each, alternating" in out
    assert "kapture_pipeline_mapping.py -v info -i ./mapping" in out
    assert "kapture_pipeline_image_retrieval_benchmark.py" in out and "--config 2" in out
    assert "all --configfile" in out and "config/tutorial.yaml" in out
    assert "missing for a real run: kapture-localization" in out


def test_the_shim_names_kaptures_tools_as_kapture_localization_calls_them(tmp_path):
    bin_ = tmp_path / "bin"
    bin_.mkdir()
    (bin_ / "kapture_merge").write_text("#!/bin/sh\n")
    (bin_ / "kapture_import_colmap.py").write_text("#!/bin/sh\n")  # has its .py already
    shim = sbs.kapture_path_shim(bin_, tmp_path / "shim")
    assert (shim / "kapture_merge.py").resolve() == (bin_ / "kapture_merge").resolve()
    assert not (shim / "kapture_import_colmap.py").exists()


def test_summary_medians_and_ratio():
    rows = [{"tool": t, "wall_s": w, "cpu_s": c, "load1_before": 1.0, "load1_after": 2.0}
            for t, w, c in [("kapture", 100, 50), ("ours", 40, 30), ("kapture", 120, 60),
                            ("ours", 60, 20), ("kapture", 110, 55), ("ours", 50, 25)]]
    summary = sbs.summarise(rows)
    assert summary["median_wall_s"] == {"ours": 50, "kapture": 110}
    assert summary["ratio_wall"] == round(50 / 110, 3)
    assert summary["ratio_cpu"] == round(25 / 55, 3)
    assert summary["load1_range"] == [1.0, 2.0]


def test_relative_tool_paths_are_made_absolute(tmp_path, monkeypatch):
    """The runs change into their own folders: a relative --kapture-bin must still be found."""
    bin_ = tmp_path / "venv-kl" / "bin"
    bin_.mkdir(parents=True)
    for name in (*sbs.KAPTURE_SCRIPTS, "colmap"):
        (bin_ / name).write_text("#!/bin/sh\n")
        (bin_ / name).chmod(0o755)
    monkeypatch.chdir(tmp_path)
    tools = sbs.find_tools(tmp_path, "venv-kl/bin", "venv-kl/bin/colmap", None)
    assert tools.kapture_bin == bin_
    assert tools.colmap == str(bin_ / "colmap")
