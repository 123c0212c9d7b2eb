"""Interactive relighting: a session opened once per transfer and camera, then ``frame(lighting)``
many times (kernels/relight.cl); it serves ``pyclrender relight``, ``bench relight`` and the
viewer.

Kept free of imports so that ``import pyclrender`` stays cheap: ``pyclrender/__init__.py`` imports
this package before it binds the API function of the same name (``pyclrender.relight``), and the
session is imported from ``pyclrender.relight.session``.
"""
