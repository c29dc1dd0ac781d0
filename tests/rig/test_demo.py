"""make demo's job: the rig runs the firmware through the paper scenario, then verify,
analyze --truth and plot write DIR/report.md and the figures."""

import json

import pytest

from strapdown import cli


def _rig_ready():
    try:
        from strapdown import sim

        sim.locate_firmware(build=False)
        sim.locate_rig(build=False)
        return True, ""
    except Exception as exc:  # noqa: BLE001
        return False, f"firmware/rig not built ({exc}); run `make firmware rig`"


READY, WHY = _rig_ready()


@pytest.mark.skipif(not READY, reason=WHY)
def test_demo_short_paper_run(tmp_path, capsys):
    out = tmp_path / "demo"
    rc = cli.main(["demo", "-o", str(out), "--seconds", "10", "--no-external", "--no-calibration"])
    text = capsys.readouterr().out
    report = (out / "report.md").read_text()
    assert "## verify" in report and "## analyze --truth" in report and "## Figures" in report
    v = json.loads((out / "verify.json").read_text())
    checks = {c["name"]: c for c in v["checks"]}
    assert checks["replay"]["ok"], checks["replay"]["detail"]  # bit-exact on the rig's log
    assert checks["blocks"]["ok"] and checks["samples"]["ok"]
    a = json.loads((out / "analyze.json").read_text())
    for k in ("onboard_cf", "onboard_kf"):
        assert a["rmse"][k]["roll"] < 5 and a["rmse"][k]["pitch"] < 5, a["rmse"][k]
    for f in ("fig04_raw_time_histories.png", "fig08_cf_kf_quat.png", "fig11_accel_ned.png"):
        assert (out / f).exists()
    assert rc == (0 if v["ok"] else 1), text
