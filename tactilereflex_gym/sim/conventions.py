"""Names and frames shared by the MJCF scene, the tactile camera model and the envs.

Sensor frames: each fingertip has a site ``tactile_left`` / ``tactile_right`` at the centre of the
gel's sensing surface. Site axes: +z is the gel's outward normal (towards the grasped object),
+x is the image x axis (columns, left to right) and +y is the image y axis (rows, top to bottom),
which points along gravity when the gripper is upright.
"""

PAD_GEOMS = ("pad_left", "pad_right")
"""Gel pad collision geoms (the only gripper geoms that touch the object)."""
TACTILE_SITES = ("tactile_left", "tactile_right")
SENSOR_SIDES = ("left", "right")

OBJECT_GEOM_GROUP = 3
"""Geom group of every geom of the grasped object (cup wall patches included): the tactile
ray casts see only this group, unless the model has geoms in ``OBJECT_IMAGE_GROUP``."""
OBJECT_IMAGE_GROUP = 5
"""Non-colliding geoms that stand for the object's true surface where its collision geom is a
simplified stand-in (the cup wall: the physics keeps a vertical line contact, the image sees the
tapered wall). When a model has any, the tactile rays see this group instead of
``OBJECT_GEOM_GROUP``; the loads still come from contacts with ``OBJECT_GEOM_GROUP`` geoms."""
CUP_BODY = "cup"
GEL_HALF_SIZE = (0.012, 0.009)
"""Half extents (x, y) of the gel sensing area in metres, 4:3 like the 640x480 image."""
GEL_FLAT_HALF_LEN = 0.002
"""Half-height (m, along image y) of the flat crest of the crowned gel."""
GEL_CROWN_RADIUS = 0.03
"""Radius (m) of the gel's crown beyond the flat crest, in the image y direction: the gel surface
lies ``R - sqrt(R^2 - (|y| - GEL_FLAT_HALF_LEN)^2)`` behind the crest plane (no crown along x).
The physics pad is the flat crest (a box ``GEL_FLAT_HALF_LEN`` high), the tactile model adds the
crown to the ray-cast gap (docs/simulator.md, "Gel crown")."""

# --- extensions by the simulator (names used by sim/scene.py, sim/world.py and the envs) ---
OBJECT_VISUAL_GROUP = 1
"""Visual-only geoms (the cup's rigid shell drawing, the water drawing): not seen by the tactile
rays, so the rays see the compliant wall patch, which is what the pad touches."""
GRIP_SITE = "grip_center"
"""Site midway between the two pad surfaces; its frame is the gripper frame (z approach, y closing
axis towards the left pad, x towards gravity when upright)."""
STROKE_TENDON = "stroke"
"""Fixed tendon = left + right finger joint = opening between the two pad surfaces (m)."""
GRIPPER_ACTUATOR = "gripper"
FINGER_JOINTS = ("finger_left", "finger_right")
WALL_BODIES = ("wall_left", "wall_right")
"""Soft cup wall patches under the left / right pad (absent on a rigid cup)."""
SUPPORT_BODY = "support"
TARGET_BODY = "target"
LIQUID_BODY = "liquid"
TIMESTEP = 0.002
"""Physics step (s)."""
