"""Scenarios with ground truth and the virtual-rig runner (docs/scenarios.md).

sc = strapdown.sim.make_scenario("paper", seconds=40, seed=1)   # arrays, no files
strapdown.sim.write_rigin("x.rigin", sc.rows)                    # or sc.write(DIR)
res = strapdown.sim.run("paper", seconds=10, seed=1, out_dir="build/sim")
res.log_path, res.truth_path, res.report
tr = strapdown.sim.truth_at(strapdown.read_log(res.log_path), res.truth_path, res.rig_report)
"""

from .rigfile import RigFileError, pack_rows, read_rigin, write_rigin
from .runner import SimError, SimResult, locate_firmware, locate_rig, repo_root, run
from .scenarios import SCENARIOS, Scenario, make_scenario, scenario_names
from .sensors import MOUNT_GY87, MOUNTS, Environment, SensorErrors
from .truth import Truth, estimate_offset, interpolate, read_truth, truth_at

__all__ = [
    "make_scenario",
    "Scenario",
    "SCENARIOS",
    "scenario_names",
    "write_rigin",
    "read_rigin",
    "pack_rows",
    "RigFileError",
    "Environment",
    "SensorErrors",
    "MOUNTS",
    "MOUNT_GY87",
    "Truth",
    "read_truth",
    "truth_at",
    "interpolate",
    "estimate_offset",
    "run",
    "SimResult",
    "SimError",
    "locate_firmware",
    "locate_rig",
    "repo_root",
]
