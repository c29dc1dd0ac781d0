"""Every host command: --help works, and a missing or non-log file gives one clear line."""

import pytest

from strapdown import cli

MINE = [
    "info",
    "verify",
    "export",
    "plot",
    "calibrate",
    "analyze",
    "noise",
    "spectrum",
    "capture",
    "device",
    "demo",
]
LOG_COMMANDS = {
    "info": [],
    "verify": [],
    "export": ["-o", "x.csv"],
    "plot": ["-o", "figs"],
    "calibrate": ["--static"],
    "analyze": [],
    "noise": [],
    "spectrum": [],
}


@pytest.mark.parametrize("name", MINE)
def test_help(name, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main([name, "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert "usage: strapdown " + name in out


def test_commands_are_discovered():
    p = cli.build_parser()
    names = set(p._subparsers._group_actions[0].choices)
    assert set(MINE) <= names


@pytest.mark.parametrize("name", sorted(LOG_COMMANDS))
def test_missing_and_non_log_files(name, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli.main([name, str(tmp_path / "missing.bin"), *LOG_COMMANDS[name]]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no such file" in err
    junk = tmp_path / "junk.txt"
    junk.write_text("time,ax,ay,az\n0,1,2,3\n" * 50)
    assert cli.main([name, str(junk), *LOG_COMMANDS[name]]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a Strapdown log" in err
    assert cli.main([name, str(tmp_path), *LOG_COMMANDS[name]]) == 1
    assert "is a directory" in capsys.readouterr().err


def test_unknown_major_version_is_rejected(tmp_path, capsys):
    from strapdown.log import writer as logwriter

    data = logwriter.make_log(logwriter.make_records(20), header=logwriter.header_block(version=(9, 0)))
    p = tmp_path / "v9.bin"
    p.write_bytes(data)
    assert cli.main(["info", str(p)]) == 1
    assert "version 9.0" in capsys.readouterr().err


def test_info_summary(tmp_path, capsys):
    from strapdown.log import writer as logwriter

    p = tmp_path / "a.bin"
    p.write_bytes(logwriter.make_log(logwriter.make_records(95)))
    assert cli.main(["info", str(p)]) == 0
    out = capsys.readouterr().out
    assert "95 in 1 segment" in out and "hmc5883l" in out
    assert cli.main(["info", str(p), "--json"]) == 0
    import json

    s = json.loads(capsys.readouterr().out)
    assert s["samples"] == 95 and s["duration_s"] == pytest.approx(95 / 250)


@pytest.mark.parametrize("name", ["analyze", "noise", "spectrum", "plot", "calibrate"])
def test_log_without_header_is_refused_not_guessed(name, tmp_path, capsys):
    from strapdown.log import writer as logwriter

    data = logwriter.make_log(logwriter.make_records(300))[512:]  # header block cut off
    p = tmp_path / "nohdr.bin"
    p.write_bytes(data)
    extra = {"plot": ["-o", str(tmp_path / "f")], "calibrate": ["--static", "-o", str(tmp_path / "c.json")]}
    assert cli.main([name, str(p), *extra.get(name, [])]) == 1
    assert "header block missing" in capsys.readouterr().err
    assert cli.main(["verify", str(p)]) == 1  # verify reports it as a failed check
    assert "header MISSING" in capsys.readouterr().out
