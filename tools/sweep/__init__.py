"""Parameter sweeps of walking runs on Dask, and the cost-of-transport-against-speed sweep."""
