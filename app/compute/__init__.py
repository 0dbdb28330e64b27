"""Where the numerics run: the worker pool with its admission lanes (``pool``) and the jobs it
runs (``tasks``: prepare, solve), plain functions a worker process can import."""
