"""The paper's analytic method: the interval propagation (:mod:`.propagation`) and the two laws of
the drift rate it freezes on each interval, eq. (8) (:mod:`.liouville`) and eq. (7)
(:mod:`.elliptic`), behind one protocol (:mod:`.rate_law`).
"""
