"""scripts/calibration_bound.py: its link model and Jacobian against the
simulator's truth (the bound in docs/validation.md rests on them)."""
import os
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "scripts"))
import calibration_bound as cb  # noqa: E402


@pytest.fixture(scope="module", params=["chair", "robot"])
def data(request):
    tmp = tempfile.mkdtemp(prefix="jk_bound_test_")
    pre, _ = cb.trial(tmp, request.param, 3, "good", 20)
    return cb.load(pre)


def test_the_link_holds_at_the_truth(data):
    # noise-free rates and specific forces, the true orientations and r: the
    # two sensors' joint-centre specific forces agree to the differences' error
    y = cb.residual(data)
    assert np.sqrt(np.mean(np.sum(y ** 2, 1))) < 2e-3
    # and a wrong r or bias breaks it
    theta = np.zeros(15)
    theta[9] = 0.01
    assert np.sqrt(np.mean(np.sum(cb.residual(data, theta) ** 2, 1))) > 5 * np.sqrt(np.mean(np.sum(y ** 2, 1)))


def test_the_jacobian_is_the_links_derivative(data):
    A = cb.jacobian(data)
    y0 = cb.residual(data)
    for p in range(15):
        h = np.zeros(15)
        h[p] = 1e-6
        numeric = (cb.residual(data, h) - cb.residual(data, -h)) / 2e-6
        scale = max(np.abs(A[:, :, p]).max(), 1e-9)
        assert np.abs(numeric - A[:, :, p]).max() < 1e-5 * scale + 1e-7, p
    assert y0.shape == A.shape[:2]


def test_the_bound_scales_with_the_noise(data):
    # without a prior's weight (priors as tight as the link would pin b and r) the
    # bound of a linear model is proportional to the noise
    lo, hi = cb.bound(data, 0.01, 1e3, 1e3), cb.bound(data, 0.04, 1e3, 1e3)
    ratio = np.sqrt(np.diag(hi)[:3] / np.diag(lo)[:3])
    assert np.allclose(ratio, 4.0, rtol=0.01)  # the hinge's unobservable parts rest on the weak priors
