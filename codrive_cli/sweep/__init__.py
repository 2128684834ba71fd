"""Parameter sweeps: a sweep YAML expands to many scenarios, run on local processes or Ray, resumably.

    spec = load_sweep("scenarios/sweeps/paper_table2.yaml")
    result = run_sweep(restrict(spec, seeds="3"), executor="local", jobs=2)
"""

from codrive_cli.sweep.runner import SweepResult, plan, run_sweep
from codrive_cli.sweep.spec import METHOD_PRESETS, PlannedRun, SweepError, SweepSpec, expand, load_sweep, restrict

__all__ = ["METHOD_PRESETS", "PlannedRun", "SweepError", "SweepResult", "SweepSpec", "expand", "load_sweep", "plan",
           "restrict", "run_sweep"]
