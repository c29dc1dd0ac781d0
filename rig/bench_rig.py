"""Rig speed benchmark: simulated seconds per wall / CPU second for the real firmware
logging at its default rate (serial stream, `start` sent at 0.3 s) and for the probe.
Merges rig_* figures into build/bench/results.json (`make bench-rig`)."""
import json
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import rigtools as rt  # noqa: E402


def main(argv):
    results = Path(argv[1]) if len(argv) > 1 else rt.ROOT / "build" / "bench" / "results.json"
    fw = rt.ROOT / "build" / "firmware" / "strapdown.elf"
    seconds = 20.0
    out = {}
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        rigin = rt.constant_rigin(d / "s.rigin", seconds=seconds + 1)
        (d / "start.txt").write_text("@0.3 start\n")
        if fw.exists():
            r = rt.run_rig(d / "fw", rigin, "--uart-in", d / "start.txt", "--sd", "none",
                           firmware=fw, seconds=seconds).report
            out.update(rig_fw_sim_seconds=r["simulated_seconds"],
                       rig_fw_speed_ratio_wall=r["speed_ratio"],
                       rig_fw_speed_ratio_cpu=r["speed_ratio_cpu"],
                       rig_fw_cpu_load=r["cpu_load"])
        r = rt.run_rig(d / "probe", rigin, "--sd", "none").report
        out.update(rig_probe_speed_ratio_cpu=r["speed_ratio_cpu"])
    try:
        sys.path.insert(0, str(rt.ROOT / "host"))
        from strapdown_tools.benchresults import merge
        merge(str(results), out)
    except ImportError:
        results.parent.mkdir(parents=True, exist_ok=True)
        data = json.loads(results.read_text()) if results.exists() else {}
        data.update(out)
        results.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main(sys.argv)
