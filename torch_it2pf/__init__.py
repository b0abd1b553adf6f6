"""torch-it2pf."""
