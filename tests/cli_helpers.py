"""What the command-line tests share: run ``clutchjax`` in-process, and the check of a
one-line error (exit status 2, one line on stderr naming the problem, no traceback)."""

from clutchjax import cli


def run(capsys, *argv):
    rc = cli.main([str(a) for a in argv])  # every command's errors come back as a status, never as SystemExit
    out, err = capsys.readouterr()
    return rc, out, err


def assert_one_line_error(rc, out, err, match):
    assert rc == 2, (rc, err)
    assert err.count("\n") == 1 and match in err, err
    assert "Traceback" not in err
