"""Scoring layouts against labelled datasets (torch-free): ``evaluate`` runs a model over a
dataset and reports 2D/3D IoU and height error, ``compare`` pairs two reports, ``visualization``
draws predicted and true boundaries."""
