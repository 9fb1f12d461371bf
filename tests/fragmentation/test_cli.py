"""The train and synth commands end to end on a tiny synthetic database."""
import json

import pytest

from fragmentation.__main__ import main
from rockfrag.validation import InputError


def test_synth_train_and_resume(tmp_path, capsys):
    data = tmp_path / "data"
    assert main(["synth", "--out", str(data), "--levels", "2,2,2,2,2,3,3", "--n-test", "40"]) == 0
    out = tmp_path / "models"
    args = ["train", "--database", str(data / "train.csv"), "--test-database", str(data / "test.csv"),
            "--out", str(out), "--hidden", "5,10", "--folds", "2"]
    assert main(args) == 0
    for name in ("nn.joblib", "nn.json", "interp.joblib", "interp.json", "evaluation.md", "evaluation.json",
                 "parity.png", "resample.joblib", "distribution.png"):
        assert (out / name).is_file(), name
    report = json.loads((out / "evaluation.json").read_text())
    assert set(report["point_metrics"]) == {"nn", "interp"} and "resample" in report["methods"]
    assert report["point_metrics"]["nn"]["n_test"] == 40 and report["n_points"] == 40
    assert report["models"]["nn"]["selection"]["stage2"]["hidden"] in (5, 10)
    assert "| stage-1 accuracy |" in (out / "evaluation.md").read_text()
    from rockfrag.version import code_version
    assert report["evaluated_by_code_version"] == code_version()          # who evaluated, beside who trained
    capsys.readouterr()
    assert main(args) == 0                          # a second run reuses the finished models
    assert capsys.readouterr().err.count("reusing") == 3

    # two held-out files are one held-out set: the report on both halves is the report on the whole
    import pandas as pd
    whole = pd.read_csv(data / "test.csv")
    whole.iloc[:25].to_csv(tmp_path / "a.csv", index=False)
    whole.iloc[25:].to_csv(tmp_path / "b.csv", index=False)
    evaluate = ["evaluate", "--models", str(out / "resample.joblib"), "--database", str(data / "train.csv"),
                "--samples", "50", "--test-database"]
    assert main(evaluate + [str(data / "test.csv"), "--out", str(tmp_path / "one")]) == 0
    assert main(evaluate + [str(tmp_path / "a.csv"), str(tmp_path / "b.csv"), "--out", str(tmp_path / "two")]) == 0
    one, two = (json.loads((tmp_path / d / "evaluation.json").read_text()) for d in ("one", "two"))
    assert two["n_points"] == 40
    assert "held-out set: a.csv (25 impacts), b.csv (15 impacts)" in (tmp_path / "two/evaluation.md").read_text()
    scores = [{k: v for k, v in r["methods"]["resample"].items() if k != "cpu_s_per_sample"} for r in (one, two)]
    assert scores[1] == scores[0]


def test_evaluate_names_two_models_of_one_method_by_their_files():
    # the second of two resample models once overwrote the first in the report (both named by path.stem)
    import doctest
    from pathlib import Path
    import fragmentation.__main__ as cli
    assert doctest.testmod(cli).failed == 0
    assert cli.report_names([Path("m/nn.joblib"), Path("m/interp.joblib")], ["nn", "interp"]) == ["nn", "interp"]
    with pytest.raises(InputError, match=r"--models: m/nn.joblib given more than once"):
        cli.report_names([Path("m/nn.joblib"), Path("m/nn.joblib")], ["nn", "nn"])
