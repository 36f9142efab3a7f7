"""rheosim: rheological (partly recovering) objects on 2D finite-element meshes.

Implements Wang & Hirai, "Modeling and parameter estimation of rheological objects for
simultaneous reproduction of force and deformation": generalized serial/parallel spring-dashpot
models, a 2D FE dynamic model (Eq. 29), and fast parameter estimation (Eqs. 31-34).
"""

# Written here, not read from the installed metadata: importlib.metadata costs ~50 ms at every
# start of the CLI. tests/cli/test_help_examples.py checks it against pyproject.toml.
__version__ = "0.1.0"

__all__ = ["__version__"]
