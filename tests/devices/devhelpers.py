"""Helpers of the device-layer tests (a unique module name: ``conftest`` is taken by tests/)."""

from __future__ import annotations

from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
LOGS = REPO / "devices" / "spacemouse"


def run_cli(argv, capsys):
    """Run ``puppet ARGV`` in-process through the real entry point; (exit code, stdout, stderr)."""
    from puppet import cli

    code = cli.main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err
