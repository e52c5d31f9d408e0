"""smsrs-plan bench --scheduler: the same runs on a Dask cluster give the rows of a local run."""

import numpy as np
import pytest
from distributed import LocalCluster

from smsrs_plan.bench.runs import run_bench
from smsrs_plan.cli import main

TIMES = ("wall_time_s", "global_time_s", "polish_time_s")
CASES, METHODS = ["case1", "case3"], ["shcp", "fast"]


@pytest.fixture(scope="module")
def cluster():
    # two worker processes, as on a real cluster: tasks and results cross process boundaries
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as c:
        yield c


def _without_times(rows):
    return [{k: v for k, v in r.items() if k not in TIMES} for r in rows]


def test_cluster_run_gives_the_rows_and_histories_of_a_local_run(cluster):
    remote, remote_hist = run_bench(
        CASES, METHODS, runs=2, iterations=5, scheduler=cluster.scheduler_address
    )
    local, local_hist = run_bench(CASES, METHODS, runs=2, iterations=5, jobs=1)
    assert len(remote) == 2 * 2 * 2
    assert _without_times(remote) == _without_times(local)
    assert set(remote_hist) == set(local_hist)
    for key, h in local_hist.items():
        for field, value in h.items():
            np.testing.assert_array_equal(remote_hist[key][field], value)


def test_cli_scheduler_option_writes_the_outputs(cluster, tmp_path, capsys):
    out = tmp_path / "bench"
    assert (
        main(
            [
                "bench",
                "--cases",
                "case1",
                "--algorithms",
                "shcp",
                "--runs",
                "2",
                "--iterations",
                "3",
                "--no-plots",
                "--scheduler",
                cluster.scheduler_address,
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert (out / "runs.csv").read_text().count("\n") == 3


def test_unreachable_scheduler_is_bad_input(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr("smsrs_plan.bench.cluster.CONNECT_TIMEOUT_S", 1)
    code = main(
        [
            "bench",
            "--cases",
            "case1",
            "--algorithms",
            "shcp",
            "--runs",
            "1",
            "--scheduler",
            "tcp://127.0.0.1:9",
            "--out",
            str(tmp_path / "b"),
        ]
    )
    err = [line for line in capsys.readouterr().err.splitlines() if "warning:" not in line]
    assert code == 2 and len(err) == 1
    assert err[0].startswith("smsrs-plan: error: --scheduler") and "cannot connect" in err[0]
    assert not (tmp_path / "b").exists()


def test_an_interrupt_cancels_the_runs_left_and_does_not_wait_for_them(cluster):
    """Ctrl-C while the cluster runs: the tasks not finished are cancelled (the scheduler
    forgets them: none is queued any more; a task already running in a worker's thread runs to
    its end there, Dask cannot stop it) and the client closed at once, not waited for (the
    local pool's rule too, tests/bench/test_bench_interrupt.py). The deadline is a hang
    detector: the tasks left would take minutes."""
    import time

    from smsrs_plan.bench.cluster import map_on_cluster

    def interrupted(result):
        raise KeyboardInterrupt  # as the bench's handler raises it after a first run

    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        map_on_cluster(time.sleep, [0.1] + [60.0] * 6, cluster.scheduler_address, interrupted)
    assert time.monotonic() - t0 < 30
    deadline = time.monotonic() + 20
    while cluster.scheduler.tasks:  # released: forgotten by the scheduler
        assert time.monotonic() < deadline, list(cluster.scheduler.tasks)
        time.sleep(0.1)
