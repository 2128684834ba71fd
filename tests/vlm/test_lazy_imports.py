"""A rule-based run, and loading the VLM and memory modules, import none of the heavy libraries."""

import subprocess
import sys
import textwrap

HEAVY = ("torch", "chromadb", "litellm", "open_clip", "sentence_transformers", "transformers")

CODE = """
import sys
import codrive_cli.cli.memory, codrive_cli.vlm.dispatcher, codrive_cli.vlm.grouping, codrive_cli.memory.bank
from codrive_cli.config import validate
from codrive_cli.sim.episode import run_episode
sys.path.insert(0, {tests!r})
from support import tiny_scenario
run_episode(validate(tiny_scenario(output={{"record": False, "dir": {out!r}}})))
print(sorted({{m.split(".")[0] for m in sys.modules}} & set({heavy!r})))
"""


def test_rule_based_runs_stay_light(tmp_path):
    from support import REPO

    code = textwrap.dedent(CODE.format(tests=str(REPO / "tests"), out=str(tmp_path), heavy=HEAVY))
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip().splitlines()[-1] == "[]"
