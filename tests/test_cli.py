import json


from training.cli import main


def test_evaluate_and_scoreboard(tmp_path, capsys):
    a, b = tmp_path / "nf", tmp_path / "direct"
    assert main(["evaluate", "--policy", "nf", "--scenario", "head_on", "--episodes", "2", "--seed", "0", "--out", str(a)]) == 0
    assert main(["evaluate", "--policy", "direct", "--scenario", "head_on", "--episodes", "2", "--seed", "0", "--out", str(b)]) == 0
    ra = json.loads((a / "results.json").read_text())
    rb = json.loads((b / "results.json").read_text())
    assert len(ra["episodes"]) == 2 and ra["summary"]["collisions"]["mean"] == 0
    assert ra["episodes"][0]["metrics"]["limit_violations"] == 0
    # direct-to-goal flies head-on into the other aircraft at the same altitude
    assert rb["summary"]["collisions"]["mean"] >= 1
    assert main(["scoreboard", str(a / "results.json"), str(b), "--out", str(tmp_path / "sb")]) == 0
    md = (tmp_path / "sb" / "scoreboard.md").read_text()
    assert "| nf | head_on |" in md and "| direct | head_on |" in md and "Difference to `nf`" in md
    assert (tmp_path / "sb" / "scoreboard.png").stat().st_size > 1000
    out = capsys.readouterr().out
    assert "path eff" in out


def test_evaluate_bad_policy(capsys):
    assert main(["evaluate", "--policy", "nope", "--scenario", "head_on", "--episodes", "1"]) == 2
    assert "--policy" in capsys.readouterr().err


def test_evaluate_bad_episodes(capsys):
    assert main(["evaluate", "--policy", "direct", "--scenario", "head_on", "--episodes", "0"]) == 2


def test_scoreboard_rejects_non_results(tmp_path):
    p = tmp_path / "x.json"
    p.write_text("{}")
    assert main(["scoreboard", str(p), "--out", str(tmp_path)]) == 2
