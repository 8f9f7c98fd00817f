"""Celery workers: the job queue of the cloud (risk-map and planning jobs), on Redis."""
