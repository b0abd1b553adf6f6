"""Test helper: prepared data with a start-of-episode-context-like input column."""

import dataclasses

from torch_it2pf.training.prepared import PreparedData


def with_episode_constant_column(data: PreparedData, values: dict[int, float]) -> PreparedData:
    """``data`` with input column 0 replaced by one constant per episode (like a context);
    episodes missing from ``values`` get 0."""
    x_all = data.x_all.copy()
    for segment in data.source.episodes:
        x_all[segment.start : segment.stop, 0] = values.get(segment.episode, 0.0)
    return dataclasses.replace(data, x_all=x_all)
