"""Animation relighting: a direct-to-indirect transfer tensor over a keyframed sequence,
precomputed adaptively (explore, LPCA subspaces, reconstruct) and relit under run-time lights."""
