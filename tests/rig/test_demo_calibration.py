"""The demo's calibration step on rig logs: `calibrate --static` on the `static` scenario and
`calibrate --mag` on `mag-cal` recover the simulated board's gyro bias and hard iron."""

import json

import numpy as np
import pytest
from test_demo import READY, WHY

from strapdown import cli


@pytest.mark.skipif(not READY, reason=WHY)
@pytest.mark.parametrize("scenario,seconds", [("static", 12), ("mag-cal", 16)])
def test_calibration_from_rig_logs(scenario, seconds, tmp_path, capsys):
    from strapdown import sim

    try:
        res = sim.run(scenario, seconds=seconds, seed=3, out_dir=str(tmp_path / scenario), build=False)
    except sim.SimError as exc:
        if "older than" in str(exc) or "not found" in str(exc):
            pytest.skip(f"firmware/rig not current ({exc}); run `make firmware rig`")
        raise
    assert res.log_path, "the rig wrote no log"
    true = sim.read_truth(res.truth_path).meta["true_errors_body"]
    out = tmp_path / "calib.json"
    if scenario == "static":
        assert cli.main(["calibrate", res.log_path, "--static", "-o", str(out)]) == 0
        c = json.loads(out.read_text())
        np.testing.assert_allclose(c["gyro_bias_lsb"], np.array(true["gyro_bias_dps"]) * 131.0, atol=3.0)
        assert c["static"]["gravity_axis"] == "z" and c["static"]["gravity_sign"] == -1
    else:
        assert cli.main(["calibrate", res.log_path, "--mag", "-o", str(out)]) == 0
        c = json.loads(out.read_text())
        expect = np.array(true["mag_hard_iron_gauss"]) * 1370.0  # HMC5883L gain 0 (firmware default)
        np.testing.assert_allclose(c["mag"]["ellipsoid_center_lsb"], expect, atol=4.0)
        np.testing.assert_allclose(c["mag_hard_iron_lsb"], expect, atol=8.0)
    capsys.readouterr()
