"""Impact fragmentation module (dissertation chapter 5): will a block break at this impact, and into what.

    from fragmentation import load_model, ImpactBatch
    pred = load_model(path).predict(ImpactBatch(...), clamp=False)

Two methods behind one interface: a two-stage neural network (nn) and multilinear interpolation on the
database grid (interp). `python -m fragmentation train|bench|synth --help` for the commands.
"""
from .model import FragmentationModel, FragmentPrediction, ImpactBatch, LocalPrediction, load_model, train_model

__all__ = ["FragmentationModel", "FragmentPrediction", "ImpactBatch", "LocalPrediction", "load_model",
           "train_model"]
