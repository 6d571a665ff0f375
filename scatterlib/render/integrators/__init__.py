"""Integrators: the camera path tracer (:mod:`.path`), the light tracer (:mod:`.light`)
and the per-light choice between them (:mod:`.auto`)."""
