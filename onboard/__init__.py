"""onboard: image-based mapping and navigation for heterogeneous robots (Erinc & Carpin, IROS 2009)."""

__version__ = "0.1.0"
