"""LiDAR accumulation study (paper §4.4.1): how far a static obstacle's returns spread when the
sweeps of the last 1 s or 2 s are stacked, with and without ego-motion compensation."""

from __future__ import annotations

import torch

from fusionnet.data.sim.scenarios import get_scenario
from fusionnet.data.sim.scene import LABELS
from fusionnet.data.sim.simulator import LIDAR_HZ, Simulator
from fusionnet.ogm.accumulate import accumulate_sweeps, spread


def motion_spread(scenario: int, seed: int) -> list[dict]:
    """Spread (5-95 % range, along x) of the obstacle ahead in stacked sweeps; one row per
    (window 1 s / 2 s, compensated or not)."""
    sc = get_scenario(scenario)
    sim = Simulator(sc, seed=seed)
    t_now = round(sc.drive_time - 1.0, 1)  # still driving; 2 s of sweeps before it
    rows = []
    for window in (1.0, 2.0):
        n = int(round(window * LIDAR_HZ))
        times = [t_now - k / LIDAR_HZ for k in range(n)][::-1]
        sweeps = [sim.scan_lidar(t) for t in times]
        pts = [s.points() for s in sweeps]
        poses = [sim.trajectory.pose_matrix(t) for t in times]
        for comp in (False, True):
            acc = accumulate_sweeps(pts, poses, len(pts) - 1, comp)
            lab = torch.cat([s.label for s in sweeps])
            # the obstacle ahead: obstacle returns within 1 m of the path
            m = (lab == LABELS["obstacle"]) & (acc[:, 1].abs() < 1.0) & (acc[:, 0] > 0)
            rows.append(
                {
                    "scenario": sc.id,
                    "window_s": window,
                    "compensated": comp,
                    "sweeps": n,
                    "spread_m": spread(acc[m, 0]),
                    "n_points": int(m.sum()),
                }
            )
    return rows
