"""Figures and rerun recordings of every stage."""
