"""Impact fragmentation module (dissertation chapter 5): will a block break at this impact, and into what.

    from fragmentation import load_model, ImpactBatch
    pred = load_model(path).predict(ImpactBatch(...), clamp=False)

Three methods behind one interface: the distributional `resample` (predict(batch, clamp, rng): rng=None the
median, a numpy Generator one sample per impact), and the reference's two-stage neural network (nn) and
multilinear interpolation on the database grid (interp). `python -m fragmentation --help` for the commands.
"""
from .model import FragmentationModel, FragmentPrediction, ImpactBatch, LocalPrediction, load_model, train_model

__all__ = ["FragmentationModel", "FragmentPrediction", "ImpactBatch", "LocalPrediction", "load_model",
           "train_model"]
