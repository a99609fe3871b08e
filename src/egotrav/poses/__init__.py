"""Camera poses from a raw video: keyframes, structure from motion, gravity and metric scale."""
