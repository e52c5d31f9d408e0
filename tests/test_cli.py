"""Command-line conventions every command shares: exit codes, one-line errors, --version."""

import json
import logging

import pytest

from smsrs_plan import __version__, cli


def test_version(run_cli):
    proc = run_cli("--version")
    assert proc.returncode == 0
    assert proc.stdout.strip() == f"smsrs-plan {__version__}"


def test_help_lists_every_exit_code(run_cli):
    proc = run_cli("--help")
    assert proc.returncode == 0
    for code in cli.EXIT_CODES:
        assert f"\n  {code:>3}  " in proc.stdout


@pytest.mark.parametrize(
    "args",
    [
        ["ik"],
        ["ik", "case1", "--seed", "x"],
        ["bogus"],
        ["plan", "--from", "current"],
        ["ik", "case1", "-q", "-v"],
    ],
)
def test_argument_errors_are_one_line_and_exit_2(run_cli, args):
    proc = run_cli(*args)
    assert proc.returncode == cli.EXIT_INPUT
    assert proc.stdout == ""
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert "error:" in proc.stderr


def test_internal_error_is_one_line_and_exit_70(monkeypatch, capsys):
    def broken(args):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(cli, "_ik", broken)  # build_parser reads it when main() runs
    assert cli.main(["ik", "case1"]) == cli.EXIT_INTERNAL
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "internal error: ZeroDivisionError: a bug" in err[0]
    assert cli.main(["ik", "case1", "--verbose"]) == cli.EXIT_INTERNAL
    assert "Traceback" in capsys.readouterr().err


def test_quiet_drops_the_warnings(run_cli):
    loud = run_cli("ik", "case1")
    quiet = run_cli("ik", "case1", "--quiet")
    assert "warning:" in loud.stderr and quiet.stderr == ""
    assert loud.returncode == quiet.returncode == 0


def test_state_file_passed_as_a_case_says_so(run_cli):
    proc = run_cli("ik", "current")
    assert proc.returncode == cli.EXIT_INPUT
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and "is a state file" in err[0] and "not a case" in err[0]
    assert "not a known field" not in err[0]


def test_chain_file_passed_as_a_case_says_so(run_cli):
    proc = run_cli("ik", "smsrs9")
    assert proc.returncode == cli.EXIT_INPUT and "is a chain file" in proc.stderr


def test_unknown_name_lists_the_bundled_files_of_that_kind(run_cli):
    err = run_cli("ik", "case9").stderr
    assert "bundled cases: case1, case2, case3, contact)" in err
    assert "current" not in err and "smsrs9" not in err
    err = run_cli("plan", "--from", "nowhere", "--to", "case1").stderr
    assert "states: current" in err and "cases: case1" in err and "smsrs9" not in err


def test_wrong_q_deg_count_says_how_many(run_cli, tmp_path):
    state = tmp_path / "short.toml"
    state.write_text("q_deg = [0.0, 1.0, 2.0]\n")
    err = run_cli("plan", "--from", state, "--to", "case1").stderr
    assert "q_deg: must be a 24 array of numbers, not a list of 3 values" in err


def test_projection_warning_once_per_file_and_silenced(run_cli, tmp_path):
    proc = run_cli(
        "bench",
        "--cases",
        "case1",
        "--algorithms",
        "de",
        "--runs",
        "2",
        "--iterations",
        "2",
        "--jobs",
        "2",
        "--out",
        tmp_path / "b",
        "--no-plots",
    )
    assert proc.returncode == 0
    lines = [ln for ln in proc.stderr.splitlines() if "projected onto SO(3)" in ln]
    assert len(lines) == 1 and "case1.toml" in lines[0] and "a4" in lines[0] and "b4" in lines[0]
    quiet = run_cli(
        "bench",
        "--cases",
        "case1",
        "--algorithms",
        "de",
        "--runs",
        "2",
        "--iterations",
        "2",
        "--jobs",
        "2",
        "--out",
        tmp_path / "c",
        "--no-plots",
        "-q",
    )
    assert quiet.returncode == 0 and quiet.stderr == ""


def test_iterations_with_fast_is_said_to_be_ignored(run_cli):
    proc = run_cli("ik", "case3", "--iterations", "50")
    assert proc.returncode == 0
    assert "--iterations was ignored" in proc.stderr
    assert (
        "ignored" not in run_cli("ik", "case3", "--iterations", "50", "--method", "de+ipopt").stderr
    )


def test_ik_says_unscored_errors_do_not_count(run_cli):
    out = run_cli("ik", "case3", "-q").stdout
    assert "position errors are not scored in an attitude task" in out


def test_help_explains_method_names(run_cli):
    out = " ".join(run_cli("ik", "--help").stdout.split())
    assert "pso (LIW-PSO)" in out and "cma (CMA-ES)" in out and "shcp+ipopt" in out
    assert "--clearance-margin-m" in run_cli("plan", "--help").stdout


def test_progress_line_for_a_slow_step(caplog):
    import logging
    import time

    from smsrs_plan.progress import progress

    with caplog.at_level(logging.INFO, logger="smsrs_plan"):
        with progress("a quick step", after_s=5.0):
            pass
        with progress("a slow step", after_s=0.05):
            time.sleep(0.3)
    said = [r.getMessage() for r in caplog.records]
    assert said[0] == "a slow step ..." and said[1].startswith("a slow step: done in")
    assert len(said) == 2


def test_quiet_silences_progress(monkeypatch, capsys):
    import functools

    from smsrs_plan.ik import solve
    from smsrs_plan.progress import progress

    monkeypatch.setattr(solve, "progress", functools.partial(progress, after_s=0.0))
    assert cli.main(["ik", "case3", "--method", "de", "--iterations", "3"]) == cli.EXIT_COMPROMISE
    err = capsys.readouterr().err
    assert "IK of case3 (DE) ..." in err and "IK of case3 (DE): done in" in err
    assert (
        cli.main(["ik", "case3", "--method", "de", "--iterations", "3", "-q"])
        == cli.EXIT_COMPROMISE
    )
    assert capsys.readouterr().err == ""


def test_progress_says_nothing_and_starts_no_thread_when_nobody_listens(monkeypatch):
    import logging
    import threading

    from smsrs_plan import progress as progress_module

    timers, real_timer = [], threading.Timer

    def counted_timer(*args, **kwargs):
        timers.append(real_timer(*args, **kwargs))
        return timers[-1]

    monkeypatch.setattr(progress_module.threading, "Timer", counted_timer)
    log, level = progress_module.log, progress_module.log.level
    try:
        log.setLevel(logging.WARNING)  # the API's default: no handler shows INFO
        with progress_module.progress("quiet step", after_s=0.0):
            pass
        assert timers == []
        log.setLevel(logging.INFO)
        with progress_module.progress("listened step", after_s=60.0):
            pass
        assert len(timers) == 1
    finally:
        log.setLevel(level)


def test_ik_compiled_yes_fills_the_cache_the_default_then_uses(tmp_path, monkeypatch, run_cli):
    """`ik --compiled yes` compiles fast's functions into the cache (with the index entries the
    default's cached mode finds them by); every mode gives the same answer. New processes: the
    compiled functions of this one are cached in memory."""
    from smsrs_plan.model import compiled

    cache = tmp_path / "cache"
    monkeypatch.setenv(compiled.CACHE_ENV, str(cache))
    answers = {}
    for mode in ("no", "yes", "cached"):
        done = run_cli("ik", "case1", "--json", "--compiled", mode)
        assert done.returncode == 0, done.stderr
        answers[mode] = json.loads(done.stdout)["q_deg"]
        if mode == "no":
            assert not cache.exists() or not list(cache.iterdir())
    assert list(cache.glob("*-index-*.txt")) and list(cache.glob("*.so"))
    assert answers["no"] == answers["yes"] == answers["cached"]


def test_the_logger_is_as_it_was_after_a_command(capsys):
    """A program that runs main() and then the API logs where it did before, not to the
    command's stream (which may have closed since: pytest's capture, a pipe)."""
    log = logging.getLogger("smsrs_plan")
    before = (log.handlers[:], log.level, log.propagate)
    assert cli.main(["ik", "no-such-case"]) == cli.EXIT_INPUT
    assert "no-such-case" in capsys.readouterr().err
    assert (log.handlers, log.level, log.propagate) == before
