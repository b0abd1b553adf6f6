"""Console scripts of torch-it2pf."""
