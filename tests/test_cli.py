"""Command-line conventions every command shares: exit codes, one-line errors, --version."""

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


@pytest.mark.parametrize("args", [["ik"], ["ik", "case1", "--seed", "x"], ["bogus"],
                                  ["plan", "--from", "current"], ["ik", "case1", "-q", "-v"]])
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
