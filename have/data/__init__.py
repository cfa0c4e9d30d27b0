"""HAVE datasets: the sharded HDF5 store (shards.py), schemas and torch datasets."""
