"""Results by key: the in-process LRU in front of a shared layer (``tiered``), Redis as that
shared layer (``redis``)."""
