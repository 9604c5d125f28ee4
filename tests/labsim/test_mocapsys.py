"""MOCAP observation model: noise level, dropouts from visibility, phantoms and swaps logged."""

import numpy as np
import pytest

from labsim.errors import LabsimError
from labsim.mocapsys import MocapNoiseModel, observe

NAMES = ["RWRM", "RWRL", "LWRM", "LWRL"]


def _truth(T=4000):
    t = np.arange(T)[:, None] / 200.0
    base = np.array([[0, 0, 1000], [60, 0, 1000], [400, 0, 1000], [460, 0, 1000]], float)
    return base[None] + np.stack([100 * np.sin(t), 0 * t, 50 * np.cos(t)], axis=-1)


def test_clean_noise_level():
    X = _truth()
    obs = observe(X, np.ones(X.shape[:2], bool), NAMES, MocapNoiseModel.clean(), np.random.default_rng(0))
    assert obs.xyz.shape == X.shape and obs.injections == []
    assert np.std(obs.xyz - X) == pytest.approx(0.35, rel=0.05)


def test_dropouts_follow_visibility():
    X = _truth()
    vis = np.ones(X.shape[:2], bool)
    vis[100:200, 2] = False
    obs = observe(X, vis, NAMES, MocapNoiseModel.clean(), np.random.default_rng(0))
    assert np.isnan(obs.xyz[100:200, 2]).all() and np.isfinite(obs.xyz[:100]).all()


def test_faults_logged_and_deterministic():
    X = _truth(20000)
    m = MocapNoiseModel(phantom_rate_hz=1.0, swap_rate_per_min=6.0, flicker_rate_hz=0.2)
    a = observe(X, np.ones(X.shape[:2], bool), NAMES, m, np.random.default_rng(5))
    b = observe(X, np.ones(X.shape[:2], bool), NAMES, m, np.random.default_rng(5))
    c = observe(X, np.ones(X.shape[:2], bool), NAMES, m, np.random.default_rng(6))
    assert np.array_equal(a.xyz, b.xyz, equal_nan=True) and a.injections == b.injections
    assert not np.array_equal(a.xyz[:, :4], c.xyz[:, :4], equal_nan=True)
    kinds = {i["kind"] for i in a.injections}
    assert kinds == {"phantom", "swap", "flicker"}
    nph = sum(i["kind"] == "phantom" for i in a.injections)
    assert a.xyz.shape[1] == 4 + nph and a.names[4] == "Unlabeled01"
    sw = next(i for i in a.injections if i["kind"] == "swap")
    i0, i1 = sw["frames"]
    ka, kb = NAMES.index(sw["a"]), NAMES.index(sw["b"])
    seg = a.xyz[i0:i1, ka]
    ok = np.isfinite(seg).all(axis=1)
    assert np.abs(seg[ok] - X[i0:i1, kb][ok]).max() < 5.0  # column a carries b's trajectory


def test_bad_model():
    with pytest.raises(LabsimError, match="noise_mm"):
        MocapNoiseModel(noise_mm=-1.0)
    with pytest.raises(LabsimError, match="visible"):
        observe(_truth(10), np.ones((10, 3), bool), NAMES, MocapNoiseModel(), np.random.default_rng(0))
