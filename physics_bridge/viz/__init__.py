"""Seeing the engines: one camera convention, side-by-side frames with overlays, robot masks,
video and image files, and the scene variants urdf-fix draws (collision geometry, inertia
ellipsoids). Engine-agnostic: everything goes through `BasePhysicsEngine.render` and
`robot_mask`; the interactive windows are in `physics_bridge.viz.viewer`."""

from .camera import Camera, camera_for_engine, camera_for_points
from .frames import annotate, draw_markers, label_bar, paste_masked, side_by_side, stack
from .masks import mask_iou
from .video import VIDEO_SUFFIXES, check_video_path, write_image, write_video

__all__ = ["Camera", "camera_for_engine", "camera_for_points", "annotate", "draw_markers",
           "label_bar", "paste_masked", "side_by_side", "stack", "mask_iou", "VIDEO_SUFFIXES",
           "check_video_path", "write_image", "write_video"]
