"""ROS 1 adapters: thin rospy nodes over :mod:`semloc.pipeline` and :mod:`semloc.drivers`.

Nothing here computes: every node converts messages (:mod:`semloc.ros.convert`),
calls the layer below and publishes what it returns. Importing this package
imports neither rospy nor numpy, so the node executables can re-execute
themselves in the project's venv first (:mod:`semloc.ros._bootstrap`).

Nodes: :mod:`~semloc.ros.camera_node`, :mod:`~semloc.ros.recognition_node`,
:mod:`~semloc.ros.localization_node`, :mod:`~semloc.ros.zenoh_bridge`.
"""
