"""rheosim: rheological (partly recovering) objects on 2D finite-element meshes.

Implements Wang & Hirai, "Modeling and parameter estimation of rheological objects for
simultaneous reproduction of force and deformation": generalized serial/parallel spring-dashpot
models, a 2D FE dynamic model (Eq. 29), and fast parameter estimation (Eqs. 31-34).
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("rheosim")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.1.0"

__all__ = ["__version__"]
