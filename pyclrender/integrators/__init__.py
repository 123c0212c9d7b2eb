"""Integrators: the path tracer (the reference every method is judged against) and, later, the
caching estimators; the scene packed into OpenCL buffers for them."""
