"""The demo's CAN leg: the estimate over a virtual bus equals the estimate without CAN."""

import math

import numpy as np
import pytest

from can_bridge import demo_leg
from wmr_fmu.models.sensors import WheelEncoder


def test_estimate_over_can_equals_estimate_without_can():
    # wheel angles of a robot on a lemniscate-like wheel-speed profile, counted by the encoder model
    t = np.arange(0, 8.0, 0.02)
    theta_L = 8 * t + 3 * np.sin(0.8 * t)
    theta_R = 8 * t - 3 * np.sin(0.8 * t) + 0.2 * t ** 2
    enc = WheelEncoder(cpr=512, bits=16)  # signed readings, as the demo's encoder FMU
    out = demo_leg.run(t, enc.count(theta_L), enc.count(theta_R), r=0.05, L=0.3, cpr=512, bits=16)
    assert out["counters"]["accepted"] == t.size and out["counters"]["updates"] == t.size
    assert out["pose_can"].shape == (t.size, 3)
    np.testing.assert_array_equal(out["pose_can"], out["pose_direct"])
    assert out["max_abs_diff"] == 0.0
    np.testing.assert_allclose(out["t"], t, atol=1e-5)  # 10 us sensor-clock resolution
    # distance from the unwrapped counts (independent of both estimators)
    d = 0.05 * 2 * math.pi * (enc.raw_count(np.array([theta_L[-1], theta_R[-1]]))
                              - enc.raw_count(np.array([theta_L[0], theta_R[0]]))) / 512
    np.testing.assert_allclose(out["distance_can"], d, rtol=1e-15)
    lat = out["latency"]
    assert lat["n"] == t.size and 0 <= lat["p50"] <= lat["p99"] < 1.0


def test_demo_leg_input_errors_are_named():
    with pytest.raises(ValueError, match="t must be strictly increasing"):
        demo_leg.run([0.0, 0.0], [1, 2], [1, 2], r=0.05, L=0.3, cpr=512)
    with pytest.raises(ValueError, match="t, count_L and count_R must be 1-D of one length"):
        demo_leg.run([0.0, 1.0], [1, 2, 3], [1, 2], r=0.05, L=0.3, cpr=512)
    with pytest.raises(ValueError, match="bits = 20 exceeds the 16-bit signal"):
        demo_leg.run([0.0], [1], [1], r=0.05, L=0.3, cpr=512, bits=20)
