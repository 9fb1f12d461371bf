"""Post-processor (§5.5.4, Eq. 5-6), λ scaling and the consistency rules, on hand-computed cases."""
import numpy as np
import pytest

from fragmentation import FragmentationModel, ImpactBatch
from fragmentation.postprocess import make_consistent, restitution, scale_to_block
from fragmentation.schema import INPUTS, N_LARGEST, TABLE_5_2


def test_restitution_eq_5_6():
    v = np.array([[[3.0, -2.0, 4.0]]])
    out = restitution(v, cor_n=np.array([0.5]), cor_s=np.array([0.8]))
    np.testing.assert_allclose(out, [[[2.4, -1.6, 2.0]]], rtol=1e-15)


def test_lambda_scaling_hand_case():
    # Database block R_db = 0.1 m, M_db = 6.6 kg; caller's block R = 0.3 m (λ = 3), same density: M = 6.6 λ³.
    m_db, lam = 6.6, 3.0
    f = np.zeros((1, N_LARGEST))
    f[0, :2] = [0.5, 0.125]
    mass, radius = scale_to_block(f, np.array([m_db * lam ** 3]), np.array([0.1 * lam]))
    np.testing.assert_allclose(mass[0, :2], [3.3 * 27, 0.825 * 27], rtol=1e-14)     # m_i,db × λ³
    np.testing.assert_allclose(radius[0, :2], [0.3 * 0.5 ** (1 / 3), 0.15], rtol=1e-14)  # λ R_db (m_i/M)^(1/3)
    assert (mass[0, 2:] == 0).all() and (radius[0, 2:] == 0).all()


class FixedEstimator:
    """Returns the same raw local prediction for every impact (to test the post-processing alone)."""
    threshold = 0.5
    description = "fixed"

    def __init__(self, fragmented, count, fractions, v):
        self.out = (fragmented, count, np.asarray(fractions, float), np.asarray(v, float))

    def predict_raw(self, X):
        n = len(X)
        return (np.full(n, self.out[0]), np.full(n, float(self.out[1])),
                np.tile(self.out[2], (n, 1)), np.tile(self.out[3], (n, 1, 1)))


def fixed_model(**kw):
    md = {"method": "fixed", "description": "fixed", "fragmented_threshold": 0.5, "min_fraction": 1e-4,
          "input_ranges": {k: list(TABLE_5_2[k]) for k in INPUTS}}
    return FragmentationModel(FixedEstimator(**kw), md)


def slope_batch(cor_n=0.4, cor_s=0.5, radius=0.2, mass=50.0):
    s, c = np.sin(np.radians(30)), np.cos(np.radians(30))
    return ImpactBatch(young_c=27e9, cohesion=385e6, friction_deg=60.0, tensile=110e6, ground_young=20e9,
                       velocity=[[0.0, 0.0, -10.0]], normal=[[s, 0.0, c]], cor_n=cor_n, cor_s=cor_s,
                       block_radius=radius, block_mass=mass)


def test_full_post_processing_hand_case():
    # Vertical drop on a 30° slope: X_loc = (cos 30, 0, −sin 30), Y_loc = (0, 1, 0), Z_loc = (sin 30, 0, cos 30).
    f = np.zeros(N_LARGEST)
    f[:3] = [0.25, 0.5, 0.25]                      # unsorted on purpose; 3 fragments must sum to 1
    v = np.zeros((N_LARGEST, 3))
    v[1] = [1.0, 2.0, 3.0]                         # the largest fragment's local velocity
    v[0] = [4.0, 0.0, 1.0]
    pred = fixed_model(fragmented=True, count=3, fractions=f, v=v).predict(slope_batch())
    s, c = 0.5, np.cos(np.radians(30))
    assert pred.fragmented[0] and pred.n_fragments[0] == 3
    np.testing.assert_allclose(pred.mass[0, :4], [25.0, 12.5, 12.5, 0.0])
    np.testing.assert_allclose(pred.radius[0, :2], [0.2 * 0.5 ** (1 / 3), 0.2 * 0.25 ** (1 / 3)])
    # Eq. 5-6 with COR_s = 0.5, COR_n = 0.4: (0.5, 1.0, 1.2), then M v'.
    expected = 0.5 * np.array([c, 0, -s]) + 1.0 * np.array([0, 1, 0]) + 1.2 * np.array([s, 0, c])
    np.testing.assert_allclose(pred.velocity[0, 0], expected, atol=1e-12)
    np.testing.assert_allclose(pred.velocity[0, 1], 2.0 * np.array([c, 0, -s]) + 0.4 * np.array([s, 0, c]),
                               atol=1e-12)
    assert (pred.velocity[0, 3:] == 0).all() and not pred.clamped[0]


def test_intact_block_keeps_mass_radius_and_gets_the_rebound():
    v = np.ones((N_LARGEST, 3))
    pred = fixed_model(fragmented=False, count=4, fractions=np.full(N_LARGEST, 0.1), v=v).predict(slope_batch())
    assert not pred.fragmented[0] and pred.n_fragments[0] == 1
    assert pred.mass[0, 0] == 50.0 and pred.radius[0, 0] == 0.2
    assert (pred.mass[0, 1:] == 0).all() and (pred.velocity[0, 1:] == 0).all()
    # Incoming local (10 cos 60, 0, −10 sin 60) → rebound (0.5 · 5, 0, 0.4 · 8.66) → global.
    s, c = 0.5, np.cos(np.radians(30))
    expected = 2.5 * np.array([c, 0, -s]) + 0.4 * 10 * np.sin(np.radians(60)) * np.array([s, 0, c])
    np.testing.assert_allclose(pred.velocity[0, 0], expected, atol=1e-12)


def test_consistency_rules_on_random_raw_outputs():
    rng = np.random.default_rng(7)
    n = 5000
    frag = rng.random(n) < 0.6
    count = np.exp(rng.uniform(-1, 8, n)) * (rng.random(n) < 0.95)
    f = rng.normal(0.05, 0.3, (n, N_LARGEST)) * (rng.random((n, N_LARGEST)) < 0.9)
    v = rng.normal(0, 10, (n, N_LARGEST, 3))
    cnt, fr, vel = make_consistent(frag, count, f, v, min_fraction=4e-4)
    listed = np.arange(N_LARGEST)[None, :] < np.minimum(cnt, N_LARGEST)[:, None]
    assert (fr >= 0).all() and (np.diff(fr, axis=1) <= 0).all() and (fr[listed & frag[:, None]] > 0).all()
    assert (fr.sum(axis=1) <= 1 + 1e-12).all()
    assert (fr[~listed] == 0).all() and (vel[~listed] == 0).all()
    full = frag & (cnt <= N_LARGEST)
    np.testing.assert_allclose(fr[full].sum(axis=1), 1.0, rtol=1e-12)   # every fragment listed: all the mass
    assert (cnt >= 1).all() and (cnt[frag] >= 2).all()
    assert (fr[~frag, 0] == 1).all() and (fr[~frag, 1:] == 0).all()
    # velocities follow their fragment through the sort
    row = np.flatnonzero(frag & (cnt > N_LARGEST))[0]
    j = int(np.argmax(f[row]))
    np.testing.assert_allclose(vel[row, 0], v[row, j])


@pytest.mark.parametrize("field, value, words", [("cor_n", 1.5, "cor_n must lie in"),
                                                  ("block_mass", -1.0, "block_mass must be"),
                                                  ("tensile", [1.0, 2.0], r"tensile must be a scalar")])
def test_bad_batch_fields_are_refused(field, value, words):
    kw = dict(young_c=27e9, cohesion=385e6, friction_deg=60.0, tensile=110e6, ground_young=20e9,
              velocity=[[0.0, 0.0, -10.0]], normal=[[0.0, 0.0, 1.0]], cor_n=0.4, cor_s=0.5,
              block_radius=0.2, block_mass=50.0)
    kw[field] = value
    with pytest.raises(ValueError, match=words):
        ImpactBatch(**kw)
