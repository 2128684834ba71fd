"""`python -m codrive_cli.cli` is the `codrive` command, with every sub-command mounted."""

import subprocess
import sys

from support import REPO


def test_python_m_runs_the_command_with_its_sub_commands():
    result = subprocess.run([sys.executable, "-m", "codrive_cli.cli", "--help"], capture_output=True, text=True,
                            cwd=REPO, check=False)
    assert result.returncode == 0, result.stderr
    rows = [line.split() for line in result.stdout.splitlines() if line.startswith("│ ")]
    listed = {row[1] for row in rows if len(row) > 2}
    assert {"run", "sweep", "report", "view", "memory", "map", "warmup"} <= listed
