"""Sweeps of the gait space on Dask, to a Parquet table and an atlas recording."""
