"""strapdown demo --log/--truth: the report pipeline without the rig."""

import json

import hostlog_util as u

from strapdown import cli


def test_demo_report_from_log(tmp_path, capsys):
    path, truth, _, _ = u.motion_log(str(tmp_path), seconds=8)
    out = tmp_path / "demo"
    assert cli.main(["demo", "-o", str(out), "--log", path, "--truth", truth, "--no-external"]) == 0
    rep = (out / "report.md").read_text()
    assert "Overall: **OK**" in rep and "| Kalman filter (eqs. 22-33) |" in rep
    assert "fig08_cf_kf_quat.png" in rep
    assert json.loads((out / "demo.json").read_text())["verify_ok"] is True
