"""Glossy-term methods by name (MC from ``integrators``, SHRC and SDRC from ``cache``) and the image
that puts one of them into a path-traced render. A pipeline: it imports both stages below it, and
neither of them imports it."""
