"""The names of the action and state vectors and the recorded cameras (no heavy imports).

These are the data contract's vocabulary: the dataset layer, the viewer and the models read
them without loading the simulator. :mod:`patchdata.tasks.base` re-exports them.
"""

ACTION_NAMES = ("dx", "dy", "dz", "qx", "qy", "qz", "qw", "gripper")
"""The action: end-effector translation for this step (world frame, metres), target
orientation as a quaternion (x, y, z, w), gripper command (-1 open, +1 close, 0 hold)."""
STATE_NAMES = ("eef_x", "eef_y", "eef_z", "eef_qx", "eef_qy", "eef_qz", "eef_qw", "gripper_width", "contact")
CAMERAS = ("overhead", "angled", "wrist")
"""Cameras every task records: two fixed ones aimed at the scene and the Panda's
eye-in-hand camera."""
CAMERA_SOURCES = {"wrist": "robot0_eye_in_hand"}
"""MuJoCo camera behind a patchdata camera name, where the two differ (robosuite's own
eye-in-hand camera on the Panda's hand)."""
