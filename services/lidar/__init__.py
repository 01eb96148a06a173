"""LiDAR service: 2D scans by raycasting in the sim host's scene."""
