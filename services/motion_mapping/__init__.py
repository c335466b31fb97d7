"""Motion mapping: a Kinect skeleton to NAO joint targets, support mode and locomotion (seeds 1-2)."""
