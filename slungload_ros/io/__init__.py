"""ROS-free plumbing that the nodes and the tools share; no rclpy here.

Bag folders (:mod:`.bag`), the field layouts of the graph's JointState topics
(:mod:`.msg_layout`), message stamps (:mod:`.stamps`), rate meters (:mod:`.rate`) and Linux
process scheduling (:mod:`.scheduling`). It sits above core and below links, sim, nodes and
tools (test/test_layers.py), so the recorder node and ``slungload record`` write bags through
the same code without the nodes importing the tools.
"""
