"""The scene and its geometry: the placed scene, meshes and their convex pieces, exact distances."""
