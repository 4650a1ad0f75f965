"""Prediction files: reading a user's predictions (`read`: mpbench's npz and parquet, the
Argoverse 2 challenge parquet, argoverse-api's h5) and writing submissions (`write`)."""
