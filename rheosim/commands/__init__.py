"""One module per command (``mesh``, ``simulate``, ``fit_shape``, ``fit_force``, ``report``):
its ``run_*`` function (config → engine → output files, returning a ``Summary``), its summary
rows and its plots. ``common`` and ``fitting`` hold what several commands share; ``runsize``
and ``fit_checks`` the checks before and after a run. ``rheosim.cli`` only wires Typer to the
``run_*`` functions."""
