"""OpenCL kernels (``*.cl``) and the thin layer that picks a device, builds and caches programs."""
