"""Perception: the camera's skeletons tracked into 75-frame windows, classified by ProxEmo, associated
with lidar points (the paper's Fig. 2 up to the emotions that reach the costmap)."""
