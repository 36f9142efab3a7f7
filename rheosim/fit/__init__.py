"""Parameter estimation from one push-hold-release experiment (Wang & Hirai §IV-B, §V).

Modules (see docs/architecture.md, "rheosim.fit API"): ``markers`` (marker data and shape-function
interpolation), ``shape`` (γ from the held shape, Σc from the residual shape, Eq. 34), ``force``
(Eq. 33 fits, multi-start, statistics, layer selection; model pieces in ``force_model``),
``dual`` (dual-moduli, Table II), ``joint`` (force + residual-shape objective), ``selfcheck``
(FE re-simulation of a fit), ``pipeline`` (the paper's steps in order), ``options`` (the
fits' option values), ``stats``. Every fit takes the test as one value, the
:class:`rheosim.fe.protocol.Protocol`; the paper's fits refuse one that is not push-hold.
Beyond push-hold: ``schedule`` (plate displacement schedules, the Protocol adapter, the
lift-off check) with ``force.fit_force_schedule`` (analytic route, any displacement-controlled
schedule), ``fe_loop`` (FE-in-the-loop fit for lift-off and creep) and ``texture_profile`` (TPA).
"""
