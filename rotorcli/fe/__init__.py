"""Finite-element model of the multi-shaft system (thesis Chapter 3, Appendix A)."""
