"""Long work as jobs: the job store, sweep expansion, the Celery engine, the embedded runner.

``app.jobs.sweep`` (pure: validation, cases, chunks, result), ``app.jobs.store`` (Redis or memory
state), ``app.jobs.work`` (what a job does, wherever it runs), ``app.jobs.engine`` (Celery),
``app.jobs.service`` (the web side: submit, read, wait, cancel). Workers: ``python -m app.worker``.
"""
