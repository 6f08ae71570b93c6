"""Analyses of the model, without simulating it: the observer certificate (P1, P2) and the size of each
controller's step laws (P6).  The claims (:mod:`flexlab.claims`) judge their numbers."""
