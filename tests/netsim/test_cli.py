"""The clocknet command: demo output, exit status, no tracebacks."""

from __future__ import annotations

import subprocess
import sys

import pytest

from netsim.cli import main


def test_demo_prints_summary(capsys, tmp_path) -> None:
    assert main(["demo", "--nodes", "10", "--duration-s", "5", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "loss rate" in out and "mean delay (ms)" in out
    assert (tmp_path / "messages.parquet").exists()


@pytest.mark.parametrize(
    "argv, text",
    [
        (["demo", "--nodes", "1"], "nodes must be >= 2"),
        (["demo", "--loss-p", "1.5"], "loss_p must be a probability"),
        (["demo", "--duration-s", "-3"], "until_s must be > 0"),
        (["demo", "--nodes", "many"], "invalid int value"),
        (["nonsense"], "invalid choice"),
    ],
)
def test_bad_input_exits_2_with_one_line(argv: list[str], text: str) -> None:
    proc = subprocess.run([sys.executable, "-m", "netsim.cli", *argv], capture_output=True, text=True)
    assert proc.returncode == 2
    assert text in proc.stderr
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
