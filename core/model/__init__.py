"""The drift model: the Earth and the site, rotations, the drift polynomial, the acceleration
history, and the compiled model the methods share (:mod:`core.model.compiled`).

No re-exports here: ``core.types`` imports :mod:`core.model.earth`, and importing the compiled
model from this file would import ``core.types`` back while it is being initialized.
"""
