"""capture-replay: read recordings (NTU .skeleton, BVH, C3D, DeepMimic clips) into Kinect v2 skeletons and replay them."""
