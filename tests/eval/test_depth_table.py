"""The scenario evaluation's depth table when a densifier fails on some frames: its row is the mean
over the frames it densified and says how many failed (one failing frame of the CP baseline on
development rendering 5 crashed the whole evaluation with ``KeyError: 'cp'``)."""

import math

from fusionnet.eval.report import _depth
from fusionnet.eval.tasks.scenarios import depth_table


def test_a_densifier_failing_on_some_frames_is_counted_not_fatal():
    ok = {"mae": 1.0, "rmse": 2.0, "n": 10, "ms": 5.0}
    acc = {
        2: [
            {"gp": ok, "cp": {"mae": 3.0, "rmse": 4.0, "n": 10, "ms": 9.0}},
            {"gp": {**ok, "mae": 3.0}, "cp": {"error": "ValueError: non-finite depths"}},
        ],
        3: [{"gp": ok, "cp": {"error": "ValueError: non-finite depths"}}],
    }
    rows = {(r["scenario"], r["method"]): r for r in depth_table(acc)}
    assert rows[("scenario2", "depth:gp")]["mae"] == 2.0 and "failed_frames" not in rows[("scenario2", "depth:gp")]
    cp2 = rows[("scenario2", "depth:cp")]
    assert (cp2["mae"], cp2["ms"], cp2["failed_frames"]) == (3.0, 9.0, 1) and "non-finite" in cp2["error"]
    cp3 = rows[("scenario3", "depth:cp")]
    assert cp3["failed_frames"] == 1 and "mae" not in cp3  # failed everywhere: the error alone
    md = "\n".join(_depth(list(rows.values()), 40.0))
    assert "failed on some frames" in md and "non-finite depths" in md
    assert not math.isnan(rows[("scenario3", "depth:gp")]["rmse"])
