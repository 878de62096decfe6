"""Campaigns: many runs flown from one spec, on this machine or a Dask cluster, and their reports."""
