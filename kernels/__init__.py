"""OpenCL C sources; shipped inside the package as pyclrender.kernels."""
