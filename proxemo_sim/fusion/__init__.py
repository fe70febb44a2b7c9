"""Proxemic fusion: comfort spaces from emotion and view group, and the costmap they dilate lidar
points into (the paper's Section IV)."""
