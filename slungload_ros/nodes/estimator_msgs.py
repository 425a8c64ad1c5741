"""The estimator node's outputs as messages: estimate, odometry, swing and load.

Split from nodes/estimator_node.py to keep that file about its inputs and clock; the
contents come from the ROS-free layouts (io/msg_layout.py, io/odometry.py, io/load_msg.py).
"""

from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState

from ..core.filter_feed import FilterStep
from ..core.load_id import LoadEstimate
from ..io.load_msg import LOAD_NAMES, load_positions
from ..io.msg_layout import STATE_FIELDS
from ..io.odometry import odometry_fields
from ..io.stamps import time_from_ns
from .qos import LATCHED, STREAM
from .state_codec import state_positions

__all__ = ['EstimatorOutputs']


class EstimatorOutputs:
    """Publishers of estimator/state, estimator/odometry, estimator/swing (STREAM) and
    estimator/load (LATCHED: a late subscriber gets the identification at once).

    estimator/state is a link topic (nodes/intra.py): in the composed chain it goes to the
    controller in the process too."""

    def __init__(self, node, world: str, child: str):
        self.world = world
        self.child = child
        self.pub_state = node.create_link_publisher(JointState, 'estimator/state', STREAM)
        self.pub_odom = node.create_publisher(Odometry, 'estimator/odometry', STREAM)
        self.pub_swing = node.create_publisher(JointState, 'estimator/swing', STREAM)
        self.pub_load = node.create_publisher(JointState, 'estimator/load', LATCHED)

    def publish(self, stamp: int, step: FilterStep) -> None:
        """One filter step, stamped ``stamp`` [ns]."""
        t = time_from_ns(stamp)
        est = step.estimate
        xi = est.xi
        st = JointState()
        st.header.stamp = t
        st.header.frame_id = self.world
        st.name = list(STATE_FIELDS)
        st.position = state_positions(est)
        self.pub_state.publish(st)

        f = odometry_fields(xi, step.variance, step.rot)
        od = Odometry()
        od.header.stamp = t
        od.header.frame_id = self.world
        od.child_frame_id = self.child
        pos = od.pose.pose.position
        pos.x, pos.y, pos.z = f.position
        if step.orientation is not None:
            o = od.pose.pose.orientation
            o.x, o.y, o.z, o.w = (float(v) for v in step.orientation)
        tw = od.twist.twist.linear
        tw.x, tw.y, tw.z = f.velocity_body
        od.pose.covariance = f.pose_covariance
        od.twist.covariance = f.twist_covariance
        self.pub_odom.publish(od)

        sw = JointState()
        sw.header.stamp = t
        sw.header.frame_id = self.world
        sw.name = ['theta_l', 'phi_l']
        sw.position = [float(xi[3]), float(xi[4])]
        sw.velocity = [float(xi[8]), float(xi[9])]
        self.pub_swing.publish(sw)

    def publish_load(self, stamp: int, est: LoadEstimate) -> None:
        """The identification now (io/load_msg.py layout), stamped ``stamp`` [ns]."""
        m = JointState()
        m.header.stamp = time_from_ns(stamp)
        m.header.frame_id = self.world
        m.name = list(LOAD_NAMES)
        m.position = [float(v) for v in load_positions(est)]
        self.pub_load.publish(m)
