"""The methods that solve the compiled model: the numerical reference (:mod:`.reference`), the
paper's analytic interval propagation (:mod:`.analytic`), the Chebyshev-Picard iteration
(:mod:`.picard`), the cost model behind ``auto`` (:mod:`.cost`) and the one method table with
``predict`` and ``compare`` (:mod:`.solve`).
"""
