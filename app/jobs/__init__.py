"""Long work as jobs: the job store, sweep expansion, the Celery engine, the embedded runner.

``app.jobs.sweep_plan`` (pure: validation, the plan, its cases), ``app.jobs.sweep`` (chunks of
cases, the result), ``app.jobs.store`` (Redis or memory state), ``app.jobs.work`` (what a job
does, wherever it runs), ``app.jobs.engine`` (Celery), ``app.jobs.backends`` (where the web side
sends a job: Celery or its own pool), ``app.jobs.service`` (the web side: submit, read, wait,
cancel). Workers: ``python -m app.worker``.
"""
