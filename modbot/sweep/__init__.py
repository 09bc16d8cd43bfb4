"""Sweeps: a grid of training trials (arms × seeds) run on Ray, evaluated with Table 1's protocol, and judged with
seed-paired statistics (``modbot sweep``)."""
