"""What the CLI tests read of a command's output (imported as a plain module, as chains.py)."""


def one_line_error(capsys, *needles) -> str:
    """The command's stderr: exactly one line ``mmac: error: ...`` containing every needle,
    and no traceback."""
    err = capsys.readouterr().err
    lines = [ln for ln in err.strip().splitlines() if ln.startswith("mmac: error: ")]
    assert len(lines) == 1 and "Traceback" not in err, err
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]
