"""Camera service: renders RGB-D frames of configured cameras in the sim host's scene."""
