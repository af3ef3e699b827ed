"""The arm's six joints, in order: a fact of the model, which the file formats take from here.

The topic table (topics.py: every JointState of the graph) and the URDF (model/arm.py) name the
joints with :data:`JOINT_NAMES`; it lives in the model, not in the topic table, so that the physics
(model/) reaches no file format (topics.py brings the CDR encoders of bag/). This module imports nothing.
"""

JOINT_NAMES = tuple(f"joint_{i}" for i in range(1, 7))
"""The six joints, in order: the names of every JointState of the graph (and of the URDF)."""

N_JOINTS = len(JOINT_NAMES)
