"""fusionnet-report: a sweep's jobs merged into one table, read back against the jobs' own files."""

import json
import subprocess
import sys

import pytest

from fusionnet.cli.report import main
from fusionnet.eval.multirun import collect, merged_tables


def _job(root, name, overrides, f1, rows=True):
    d = root / name
    (d / ".hydra").mkdir(parents=True)
    (d / ".hydra" / "overrides.yaml").write_text("".join(f"- {o}\n" for o in overrides))
    (d / "eval.log").write_text("")
    if rows:
        r = [{"scenario": s, "method": m, "region": reg, "accuracy": 0.9, "f1": f1 + k / 100, "false_free": 0.1}
             for s in ("scenario1", "scenario3", "all") for k, m in enumerate(("lidar", "fusion:probabilistic"))
             for reg in ("image", "blind_spot")]  # fmt: skip
        depth = [
            {"scenario": s, "method": "depth:gp", "mae": m, "rmse": 2 * m}
            for s, m in (("scenario1", 1.0), ("scenario3", 2.0))
        ]
        (d / "results_full.json").write_text(json.dumps({"rows": r, "depth_rows": depth, "config": {}}))


def test_report_merges_jobs_and_names_the_unfinished(tmp_path, capsys):
    _job(tmp_path, "0_data.test_seed=0", ["data.test_seed=0"], 0.5)
    _job(tmp_path, "1_data.test_seed=20", ["data.test_seed=20"], 0.7)
    _job(tmp_path, "2_data.test_seed=21", ["data.test_seed=21"], 0.0, rows=False)
    jobs = collect(tmp_path)
    assert [j.overrides for j in jobs] == [["data.test_seed=0"], ["data.test_seed=20"], ["data.test_seed=21"]]
    scores, depth = merged_tables(jobs)
    got = {(r["job"], r["method"]): r["f1"] for r in scores}
    s0, s20 = "data.test_seed=0", "data.test_seed=20"
    assert got == {(s0, "lidar"): 0.5, (s0, "fusion:probabilistic"): 0.51,
                   (s20, "lidar"): 0.7, (s20, "fusion:probabilistic"): 0.71}  # fmt: skip
    assert [(r["job"], r["mae"], r["rmse"]) for r in depth] == [
        ("data.test_seed=0", 1.5, 3.0),
        ("data.test_seed=20", 1.5, 3.0),
    ]
    assert main([str(tmp_path), "--region", "blind_spot"]) == 0
    md = (tmp_path / "report.md").read_text()
    assert "2 of 3 jobs finished" in md and "2_data.test_seed=21" in md and "region blind_spot" in md
    assert json.loads((tmp_path / "report.json").read_text())["unfinished"] == ["2_data.test_seed=21"]


@pytest.mark.parametrize("make", ["missing", "empty", "no_results", "corrupt"])
def test_report_bad_folders_are_one_line_and_exit_2(tmp_path, make):
    root = tmp_path / "sweep"
    if make != "missing":
        root.mkdir()
    if make == "no_results":
        _job(root, "0_x=1", ["x=1"], 0.5, rows=False)
    if make == "corrupt":
        _job(root, "0_x=1", ["x=1"], 0.5)
        (root / "0_x=1" / "results_full.json").write_text("{not json")
    p = subprocess.run([sys.executable, "-m", "fusionnet.cli.report", str(root)], capture_output=True, text=True)
    assert p.returncode == 2, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and p.stderr.startswith("fusionnet-report: error:")


def test_a_job_without_pooled_rows_uses_its_only_scenario_and_skips_mixed_ones(tmp_path):
    d = tmp_path / "0_data=scenario4"
    (d / ".hydra").mkdir(parents=True)
    (d / ".hydra" / "overrides.yaml").write_text("- data=scenario4\n")
    rows = [{"scenario": "scenario4", "method": "lidar", "region": "image", "f1": 0.8},
            {"scenario": "scenario1", "method": "image", "region": "image", "f1": 0.1},
            {"scenario": "scenario2", "method": "image", "region": "image", "f1": 0.2}]  # fmt: skip
    (d / "results_full.json").write_text(json.dumps({"rows": rows}))
    scores, depth = merged_tables(collect(tmp_path))
    assert scores == [{"job": "data=scenario4", "method": "lidar", "f1": 0.8}] and depth == []


def test_report_names_jobs_by_what_differs_with_differences_a_plot_and_no_nan(tmp_path, capsys):
    _job(tmp_path, "0_a", ["threads=1", "densifier=gp"], 0.5)
    _job(tmp_path, "1_b", ["threads=1", "densifier=dct"], 0.7)
    f = tmp_path / "1_b" / "results_full.json"
    data = json.loads(f.read_text())
    pooled = next(r for r in data["rows"] if (r["scenario"], r["method"], r["region"]) == ("all", "lidar", "image"))
    pooled["precision"] = float("nan")  # e.g. no pixel called free
    f.write_text(json.dumps(data))
    assert main([str(tmp_path)]) == 0
    md = (tmp_path / "report.md").read_text()
    assert "| densifier=gp | lidar |" in md and "threads=1" not in md.split("## Scores")[1]
    row = next(ln for ln in md.splitlines() if ln.startswith("| densifier=dct | lidar |"))
    assert "+0.200" in row and "| nan" not in md and "| - |" in row  # ΔF1 to the first job; undefined: -
    png = tmp_path / "report.png"
    assert png.is_file() and png.stat().st_size > 1000 and "report.png" in md
    assert main([str(tmp_path), "--baseline", "1"]) == 0
    row = next(
        ln for ln in (tmp_path / "report.md").read_text().splitlines() if ln.startswith("| densifier=gp | lidar |")
    )
    assert "-0.200" in row
    assert main([str(tmp_path), "--baseline", "7"]) == 2 and "names no finished job" in capsys.readouterr().err
