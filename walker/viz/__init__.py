"""Figures (matplotlib, the `plot` extra): runs, plans and identification fits, in the thesis'
style."""
