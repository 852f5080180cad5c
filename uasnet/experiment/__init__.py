"""Experiments: grids of scenario variants x policies x training seeds, trained and evaluated
as Ray Tune trials, aggregated into tables and figures (`uasnet experiment`)."""
