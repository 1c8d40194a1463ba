"""Results do not depend on the thread count: every shipped densifier gives bit-identical depth and
variance with 1 and 2 threads (CP gave KITTI 000002 RMSE 11.68 vs 13.92 m before it ran on one)."""

from __future__ import annotations

import os
import signal

import pytest
import torch
from hydra.utils import instantiate

from fusionnet.cli.compose import compose_option
from fusionnet.config import group_options
from fusionnet.data.holdout import ring_holdout
from fusionnet.data.readers.kitti import read_kitti_object_frame
from fusionnet.densify.cp_completion import CPDensifier
from fusionnet.geometry import estimate_rings
from tests.conftest import KITTI_ROOT, need


def _split(fid):
    f = read_kitti_object_frame(need(KITTI_ROOT), fid)
    f.ring = estimate_rings(f.points, 64, "scan")
    return f, ring_holdout(f, 4)


def _with_threads(n, fn):
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        with torch.no_grad():
            return fn()
    finally:
        torch.set_num_threads(before)


@pytest.mark.parametrize("name", group_options("densifier"))
def test_densifier_is_bit_identical_with_one_and_two_threads(name):
    f, s = _split("000000")
    grey, sparse = f.grey[None, None][..., 300:700], s.sparse[None, None][..., 300:700]  # a 352 x 400 window
    module = instantiate(compose_option("densifier", name))
    (d1, v1), (d2, v2) = (_with_threads(n, lambda: module(grey, sparse)) for n in (1, 2))
    assert torch.equal(d1, d2)
    assert (v1 is None) == (v2 is None) and (v1 is None or torch.equal(v1, v2))


def test_cp_on_the_frame_that_differed():
    f, s = _split("000002")
    grey, sparse = f.grey[None, None], s.sparse[None, None]
    d1, d2 = (_with_threads(n, lambda: CPDensifier()(grey, sparse)[0]) for n in (1, 2))
    assert torch.equal(d1, d2)
    assert _with_threads(2, lambda: (CPDensifier(iters=2)(grey, sparse), torch.get_num_threads())[1]) == 2


@pytest.mark.parametrize("name", ["gp", "gp_scenarios"])
def test_gp_on_a_dense_low_noise_scenario_frame(tmp_path, name):
    # the scenarios' dense returns make ill-conditioned patch solves: threaded products differed by 5 mm
    from fusionnet.data.sequence import Sequence
    from fusionnet.data.sim.simulate import simulate_sequence

    simulate_sequence(5, tmp_path / "s", frames=1, width=256, height=128)
    f = Sequence(tmp_path / "s").load(0)
    module = instantiate(compose_option("densifier", name))
    (d1, v1), (d2, v2) = (_with_threads(n, lambda: module(f.grey[None, None], f.sparse[None, None])) for n in (1, 2))
    assert torch.equal(d1, d2) and torch.equal(v1, v2)


def test_map_deterministic_keeps_order_grad_mode_and_thread_count():
    from fusionnet.threads import map_deterministic

    cpu = torch.device("cpu")
    seen = _with_threads(
        2,
        lambda: list(map_deterministic(lambda i: (i, torch.is_grad_enabled(), torch.get_num_threads()), range(9), cpu)),
    )
    assert [s[0] for s in seen] == list(range(9))
    assert all(not g and n == 1 for _, g, n in seen)  # no_grad from the caller, one thread each
    after = _with_threads(2, lambda: (list(map_deterministic(abs, range(3), cpu)), torch.get_num_threads())[1])
    assert after == 2  # the caller's thread count is restored


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork")
def test_pool_survives_fork():
    """The GP's chunk pool is kept per process; a forked child builds its own instead of waiting
    on threads it does not have."""
    from fusionnet.threads import map_deterministic

    before = torch.get_num_threads()
    torch.set_num_threads(2)
    cpu = torch.device("cpu")
    try:
        assert list(map_deterministic(lambda i: i * 2, range(4), cpu)) == [0, 2, 4, 6]  # parent's pool
        pid = os.fork()
    finally:
        torch.set_num_threads(before)
    if pid == 0:  # child: exit 0 only if the map completes (an alarm kills a hang)
        torch.set_num_threads(2)
        signal.alarm(20)
        ok = list(map_deterministic(lambda i: i + 1, range(4), cpu)) == [1, 2, 3, 4]
        os._exit(0 if ok else 1)
    _, status = os.waitpid(pid, 0)
    assert os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0


def test_work_inside_one_thread_still_spreads_over_the_callers_threads():
    """Inside a one_thread block the pool keeps the caller's thread count (each piece on one thread):
    the online detector's vote, on the pool, is bit-identical with 1 and 2 threads."""
    import threading

    from fusionnet.fsd.selfsup import SelfSupervisedDetector
    from fusionnet.threads import map_deterministic, one_thread, thread_budget

    cpu = torch.device("cpu")

    def inside(n):
        with one_thread(cpu):
            with one_thread(cpu):  # nested: still the outermost caller's count
                names = set(map_deterministic(lambda i: threading.current_thread().name, range(8), cpu))
                return thread_budget(), torch.get_num_threads(), names

    budget, now, names = _with_threads(2, lambda: inside(2))
    assert (budget, now) == (2, 1) and all(n.startswith("fusionnet-gp") for n in names)
    assert _with_threads(1, lambda: inside(1))[0] == 1
    assert _with_threads(2, thread_budget) == 2  # outside one_thread: the current count
    g = torch.Generator().manual_seed(0)
    det = SelfSupervisedDetector()
    for scale in (1.0, 1.2):
        det.learn(torch.randn(12, 96, 64, generator=g) * scale, (torch.rand(96, 64, generator=g) < 0.5).to(torch.int8))
    q = torch.randn(5000, 12, generator=g)
    one, two = (_with_threads(n, lambda: inside_vote(det, q, cpu)) for n in (1, 2))
    assert torch.equal(one, two) and one.shape == (5000,)


def inside_vote(det, q, cpu):
    from fusionnet.threads import one_thread

    with one_thread(cpu):
        return det.scores(q)
