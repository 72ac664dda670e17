"""MatchU (CVPR 2024): Fuse-Describe-Match pose estimation of unseen objects from RGB-D and a CAD model."""
