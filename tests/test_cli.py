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


# ------------------------------------------------------------------------------- user errors
import zipfile  # noqa: E402

import pytest  # noqa: E402


def _bad_cli_cases(tmp_path):
    """(argv, text the error line must contain) for bad command lines; built in tmp_path."""
    afile = tmp_path / "a_file"
    afile.write_text("x")
    junk = tmp_path / "junk" / "model.zip"
    junk.parent.mkdir()
    junk.write_bytes(b"PK\x03\x04 truncated")
    (junk.parent / "model.json").write_text('{"algo": "ppo"}')
    nometa = tmp_path / "nometa" / "model.zip"
    nometa.parent.mkdir()
    with zipfile.ZipFile(nometa, "w") as zf:
        zf.writestr("data", "{}")
    latin = tmp_path / "latin.json"
    latin.write_bytes(b'{"policy": "caf\xe9"}')
    empty_run = tmp_path / "empty_run"
    empty_run.mkdir()
    res = "models/scoreboard/atc5/nf/results.json"
    ev0 = ["evaluate", "--policy", "direct"]
    ev = ev0 + ["--scenario", "head_on", "--episodes", "1"]
    eh = ev0 + ["--scenario", "head_on"]
    tr = ["train", "--out", str(tmp_path / "run"), "--timesteps", "80", "--n-envs", "1", "--no-progress",
          "--no-tensorboard"]
    return [
        (ev + ["--seed", "-5"], "--seed"), (ev + ["--seed", "x"], "--seed"), (ev + ["--seed", str(2**40)], "--seed"),
        (ev + ["--substeps", "0"], "--substeps"), (ev + ["--substeps", "-1"], "--substeps"),
        (eh + ["--episodes", "0"], "--episodes"), (eh + ["--episodes", "-3"], "--episodes"),
        (eh + ["--episodes", "1.5"], "--episodes"), (ev + ["--n-aircraft", "0"], "--n-aircraft"),
        (ev + ["--out", str(afile)], "--out"), (ev + ["--out", str(afile / "sub")], "--out"),
        (ev + ["--max-episodes", "2"], "--max-episodes"),
        (["evaluate", "--policy", "direct", "--suite", "atc5", "--max-episodes", "-1"], "--max-episodes"),
        (["evaluate", "--policy", "direct", "--suite", "atc5", "--max-episodes", "0"], "--max-episodes"),
        (["evaluate", "--policy", "direct", "--suite", "nope"], "unknown suite"),
        (["evaluate", "--policy", "direct", "--suite", "atc5", "--scenario", "head_on"], "--suite"),
        (["evaluate", "--policy", "direct", "--suite", "atc5", "--seed", "3"], "--seed"),
        (["evaluate", "--policy", "nope", "--scenario", "head_on"], "--policy"),
        (["evaluate", "--policy", str(junk), "--scenario", "head_on"], "model.zip"),
        (["evaluate", "--policy", str(junk.parent), "--scenario", "head_on"], "model.zip"),
        (["evaluate", "--policy", str(nometa), "--scenario", "head_on"], "model.zip"),
        (["evaluate", "--policy", str(tmp_path / "missing.zip"), "--scenario", "head_on"], "does not exist"),
        (ev0 + ["--scenario", "nope"], "unknown scenario"),
        (ev0 + ["--scenario", str(tmp_path / "missing.json")], "no such scenario file"),
        (ev0 + ["--scenario", str(latin)], "not UTF-8"),
        (ev0 + ["--scenario", "circle", "--n-aircraft", "10000000"], "n_aircraft"),
        (ev + ["--scenario-options", "{bad"], "--scenario-options"), (ev + ["--scenario-options", "[1]"], "--scenario-options"),
        (ev0 + ["--scenario", "random", "--scenario-options", '{"n_aircraft": "x"}'], "n_aircraft"),
        (ev0 + ["--scenario", "random", "--scenario-options", '{"bogus": 1}'], "bogus"),
        (ev0 + ["--scenario", "random", "--n-aircraft", "3", "--scenario-options", '{"n_aircraft": 4}'], "n_aircraft"),
        (["scoreboard", res, "--out", str(tmp_path / "sb"), "--baseline", "nope"], "--baseline"),
        (["scoreboard", res, "--out", str(afile)], "--out"),
        (["scoreboard", str(tmp_path / "missing.json"), "--out", str(tmp_path / "sb")], "missing.json"),
        (["scoreboard", str(latin), "--out", str(tmp_path / "sb")], "latin.json"),
        (["scoreboard", str(empty_run), "--out", str(tmp_path / "sb")], "results.json"),
        (["reproduce", "paper", "--out", str(afile)], "--out"), (["reproduce", "paper", "--out", "x", "--max-steps", "0"], "--max-steps"),
        (["select", str(tmp_path / "nope")], "not a run directory"), (["select", str(empty_run)], "no complete checkpoints"),
        (tr + ["--seed", "-5"], "--seed"), (tr + ["--eval-every", "-1"], "--eval-every"),
        (tr + ["--checkpoint-every", "-5"], "--checkpoint-every"), (tr + ["--timesteps", "0"], "--timesteps"),
        (tr + ["--n-envs", "0"], "--n-envs"), (tr + ["--substeps", "0"], "--substeps"),
        (tr + ["--max-steps", "0"], "--max-steps"), (tr + ["--scale", "-1"], "--scale"), (tr + ["--scale", "nan"], "--scale"),
        (tr + ["--safety-sep", "0"], "--safety-sep"), (tr + ["--verbose", "7"], "--verbose"),
        (tr + ["--out", str(afile)], "--out"), (tr + ["--scenario", "nope"], "unknown scenario"),
        (tr + ["--algo-kwargs", '{"learning_rate": "fast"}'], "learning_rate"),
        (tr + ["--algo-kwargs", '{"bogus_kw": 1}'], "bogus_kw"), (tr + ["--algo-kwargs", "not json"], "--algo-kwargs"),
        (tr + ["--algo-kwargs", "[1]"], "--algo-kwargs"), (tr + ["--algo-kwargs", '{"gamma": 2}'], "gamma"),
        (tr + ["--algo-kwargs", '{"n_steps": 0}'], "n_steps"), (tr + ["--algo-kwargs", '{"batch_size": 1.5}'], "batch_size"),
        (tr + ["--algo-kwargs", '{"seed": 3}'], "seed"), (tr + ["--algo-kwargs", '{"ent_coef": "lots"}'], "ent_coef"),
        (tr + ["--algo", "sac", "--algo-kwargs", '{"tau": 0}'], "tau"),
        (tr + ["--algo", "sac", "--algo-kwargs", '{"n_epochs": 3}'], "n_epochs"),
        (tr + ["--reward-weights", '{"bogus": 1}'], "reward_weights"), (tr + ["--reward-weights", '{"los": "x"}'], "los"),
        (tr + ["--reference", "nf", "--eval-every", "0"], "--reference"),
        (tr + ["--reference", "nosuchmodule:Cls"], "reference"), (tr + ["--reference", "bogus"], "reference"),
        (tr + ["--scale", "0.5"], "--scale"), (tr + ["--safety-case2"], "--safety-case2"), (tr + ["--no-nf-obs"], "--no-nf-obs"),
        (tr + ["--n-aircraft", "1"], "n_aircraft"),
    ]


def test_user_errors_are_one_line_and_exit_2(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(__import__("pathlib").Path(__file__).resolve().parents[1])
    cases = _bad_cli_cases(tmp_path)
    for argv, match in cases:  # bounded: the list above
        code = main(argv)
        err = capsys.readouterr().err
        assert code == 2, (argv, code, err)
        assert "Traceback" not in err, (argv, err)
        last = err.strip().splitlines()[-1]
        assert "error:" in last and match in last, (argv, last)
        if not err.startswith("usage:"):  # our own errors: exactly one line
            assert len(err.strip().splitlines()) == 1, (argv, err)
    assert not (tmp_path / "run").exists()  # no bad train command started a run
    assert len(cases) >= 70


def test_debug_shows_the_traceback(capsys):
    with pytest.raises(ValueError, match="--policy"):
        main(["evaluate", "--debug", "--policy", "nope", "--scenario", "head_on"])


def test_help_exits_zero(capsys):
    assert main(["evaluate", "--help"]) == 0
    assert "--max-episodes" in capsys.readouterr().out
