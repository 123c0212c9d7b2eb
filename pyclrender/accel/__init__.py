"""Ray queries: a BVH built on the host and traversed in OpenCL, and an Embree backend."""
