"""Review: a path message with a far-off (but finite) waypoint must be refused with a ValueError,
which guidance_node catches, instead of an OverflowError that kills the node or a resampling
that takes seconds and gigabytes (100 km at 1 cm: 10^7 samples, 1.7 GB, 6 s) or the whole RAM."""

import math
import types

import pytest
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path as PathMsg

from crawler_sm_adrc.core.paths import Path, PathParams
from crawler_sm_adrc.nodes.guidance_node import GuidanceNode


@pytest.mark.parametrize("pts", [[(-1e308, 0.0), (1e308, 0.0)],      # length overflows to inf
                                 [(0.0, 0.0), (1e5, 0.0)],            # 10^7 samples
                                 [(0.0, 0.0), (0.0, 1e12)]])          # 10^14 samples
def test_a_path_too_long_to_resample_is_a_value_error(pts):
    with pytest.raises(ValueError, match="samples|length"):
        Path(pts)


def test_a_long_path_at_a_coarser_spacing_is_fine():
    p = Path([(0.0, 0.0), (1e5, 0.0)], spacing=1.0)
    assert math.isclose(p.length, 1e5)


def _fake_node():
    refused = []
    return types.SimpleNamespace(p=types.SimpleNamespace(path_frame="odom"),
                                 path_params=PathParams(), guidance=None,
                                 _refuse=refused.append, _set_path=lambda *a: refused.append(None),
                                 refused=refused)


def test_guidance_node_refuses_an_overflowing_path_instead_of_raising():
    msg = PathMsg()
    msg.header.frame_id = "odom"
    for x in (-1e308, 1e308):
        ps = PoseStamped()
        ps.pose.position.x = x
        msg.poses.append(ps)
    node = _fake_node()
    GuidanceNode._on_path(node, msg)        # must not raise out of the subscription callback
    assert len(node.refused) == 1 and node.refused[0] is not None
