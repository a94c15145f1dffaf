"""core/channel_params.py: batched gains are validated per robot and named where they are bad."""

from __future__ import annotations

import numpy as np
import pytest

from crawler_sm_adrc.core.channel_params import (GAIN_NAMES, ChannelGains, stack_gains,
                                                 validated_gains)
from crawler_sm_adrc.core.params import ParameterError


def test_stacked_gains_are_the_sets_column_by_column():
    sets = [ChannelGains(), ChannelGains(k1=200.0, b0=25.0)]
    stacked = stack_gains(sets)
    assert tuple(stacked) == GAIN_NAMES
    assert stacked["k1"].tolist() == [120.0, 200.0] and stacked["b0"].tolist() == [20.0, 25.0]
    with pytest.raises(ValueError, match="non-empty sequence of ChannelGains"):
        stack_gains([])


def test_a_mapping_of_arrays_broadcasts_defaults_and_names_the_bad_robot():
    g = validated_gains({"k1": np.array([100.0, 150.0, 200.0]), "b0": 10.0}, (3,))
    assert g["k1"].tolist() == [100.0, 150.0, 200.0] and g["b0"].tolist() == [10.0] * 3
    assert g["beta1"].tolist() == [ChannelGains().beta1] * 3
    with pytest.raises(ParameterError, match=r"particle 1: 'gamma'"):
        validated_gains({"gamma": np.array([0.5, 1.5, 0.5])}, (3,))
    with pytest.raises(ParameterError, match=r"unknown parameter\(s\) \['kp'\]"):
        validated_gains({"kp": 1.0}, (3,))
    with pytest.raises(ValueError, match="array gains need a batched channel"):
        validated_gains({"k1": np.array([1.0, 2.0])}, None)
