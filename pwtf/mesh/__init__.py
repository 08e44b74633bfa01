"""TSDF fusion of depth maps into the scene mesh, cleanup, workspace crop and surface metrics."""
