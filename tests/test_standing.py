"""Atlas stands under its servos in MJX, and falls without them."""

from __future__ import annotations

import numpy as np

from mjxwalk import sim


def test_stands_ten_seconds_from_perturbed_stand(chunked_rollout, mjx_model):
    trace, times, start_z, start_up = chunked_rollout(mjx_model, seconds=10.0)
    assert times[-1] == 10.0
    assert trace["finite"].all()
    height_change = np.abs(trace["pelvis_z"] - start_z[None]).max()
    assert height_change < 0.02, height_change
    tilt_deg = np.degrees(np.arccos(np.clip(trace["torso_up_z"], -1, 1))).max()
    assert tilt_deg < 5.0, tilt_deg
    # The batch really was perturbed: the copies did not start from one torso attitude.
    assert np.ptp(start_up) > 1e-5


def test_falls_with_servos_off(chunked_rollout, mjx_model):
    trace, times, start_z, _ = chunked_rollout(sim.servos_off(mjx_model), seconds=5.0)
    assert trace["finite"].all()
    fallen = trace["pelvis_z"] < 0.6
    assert fallen[-1].all(), trace["pelvis_z"][-1]
    # Everything fell well within the 5 s limit, not just at its end.
    first = times[np.argmax(fallen, axis=0)]
    assert first.max() < 5.0
    assert start_z.min() > 0.9
