"""The train and synth commands end to end on a tiny synthetic database."""
import json

from fragmentation.__main__ import main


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
    capsys.readouterr()
    assert main(args) == 0                          # a second run reuses the finished models
    assert capsys.readouterr().err.count("reusing") == 3
