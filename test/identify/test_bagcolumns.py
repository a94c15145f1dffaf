"""bagcolumns: numpy columns of a bag's long topics equal the messages decoded one by one."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bagfixtures import TS, T, header, labelled, odometry
from crawler_sm_adrc.identify import data
from crawler_sm_adrc.identify.bagcolumns import read_columns
from crawler_sm_adrc.trials.bagread import read_bag
from crawler_sm_adrc.trials.bagwrite import BagWriter, qos


def _joints(t, names, vel, eff):
    msg = T["sensor_msgs/msg/JointState"](header=header(t, ""), name=names, position=np.zeros(len(names)),
                                          velocity=np.array(vel, float), effort=np.array(eff, float))
    return TS.serialize_cdr(msg, "sensor_msgs/msg/JointState")


def _odom(t, v, w, frame):
    msg = TS.deserialize_cdr(odometry(t, 0.0, 0.0, 0.0, v, w), "nav_msgs/msg/Odometry")
    msg.header.frame_id = frame
    return TS.serialize_cdr(msg, "nav_msgs/msg/Odometry")


def _mixed_bag(path):
    """Layouts that change mid-run (frame ids, joint names and order, command labels), an
    unlabelled command, one without a right value, and a duplicate."""
    w = BagWriter(path, "mcap")
    odom = w.add_topic("/r/odom", "nav_msgs/msg/Odometry", [qos()])
    joints = w.add_topic("/r/joint_states", "sensor_msgs/msg/JointState", [qos()])
    cmd = w.add_topic("/r/track_cmd", "std_msgs/msg/Float64MultiArray", [qos()])
    rng = np.random.default_rng(3)
    for k in range(300):
        t = 10.0 + 0.01 * k
        ns = int(round(t * 1e9))
        v, om = rng.normal(size=2)
        raw = _odom(t, v, om, "odom" if k < 150 else "a_much_longer_frame")
        w.write(odom, ns, raw)
        if k == 40:
            w.write(odom, ns, raw)                       # the same bytes twice: one message
        names = ["left_track", "right_track"] if k % 100 < 70 else ["right_track", "left_track", "flipper"]
        vel, eff = rng.normal(size=len(names)), rng.normal(size=len(names))
        w.write(joints, ns, _joints(t, names, vel, eff))
        a, b = rng.normal(size=2)
        msg = (labelled(("left", "right"), (a, b)) if k < 100 else labelled(("right", "left"), (b, a)) if k < 200
               else labelled(("", ""), (a, b)) if k < 290 else labelled(("left", "spare"), (a, b)))
        w.write(cmd, ns + 1000, msg)
    w.close()
    return Path(path)


def test_columns_equal_the_messages_decoded_one_by_one(tmp_path):
    path = _mixed_bag(tmp_path / "mixed")
    bag, cols = read_columns(path, data._select)
    ref = read_bag(path)
    odom = ref.messages["/r/odom"]
    assert len(cols["/r/odom"]) == len(odom) == 300 and any("duplicate" in n for n in bag.notes)
    np.testing.assert_array_equal(cols["/r/odom"].fields["v"], [m.twist.twist.linear.x for _, m in odom])
    np.testing.assert_array_equal(cols["/r/odom"].fields["omega"], [m.twist.twist.angular.z for _, m in odom])
    np.testing.assert_array_equal(data._stamps(cols["/r/odom"]),
                                  [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for _, m in odom])
    joints = ref.messages["/r/joint_states"]
    for _, m in joints[:1] + joints[80:81]:
        assert list(m.name)[:2] in (["left_track", "right_track"], ["right_track", "left_track"])
    want_l = [m.velocity[list(m.name).index("left_track")] for _, m in joints]
    want_e = [m.effort[list(m.name).index("right_track")] for _, m in joints]
    np.testing.assert_array_equal(cols["/r/joint_states"].fields["vl"], want_l)
    np.testing.assert_array_equal(cols["/r/joint_states"].fields["ir"], want_e)
    c = cols["/r/track_cmd"].fields
    cmds = ref.messages["/r/track_cmd"]
    for k in (0, 150, 250):                  # by label, then by position when unlabelled
        d, labels = cmds[k][1].data, [x.label for x in cmds[k][1].layout.dim]
        left = d[labels.index("left")] if all(labels) else d[0]
        assert c["left"][k] == left
    assert np.isnan(c["left"][295]) and np.isnan(c["right"][295])    # no 'right' label: unusable
    assert np.isfinite(c["left"][:290]).all()
