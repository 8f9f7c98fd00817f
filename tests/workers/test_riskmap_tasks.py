"""The risk-map task is thin: it hands the job id and the Map Manager's work to the job runner and returns
the key; a job it cannot run yet becomes a Celery retry. (Through a real worker: tests/integration.)"""

from __future__ import annotations

import inspect

import pytest

from app.navigator.maps.jobs import RiskMapWork
from app.settings import RiskMapSettings, Settings
from workers import celery_app, riskmap_tasks


class FakeRunner:
    def __init__(self, answer: str | None = "the-key", raises: Exception | None = None) -> None:
        self.answer, self.raises, self.calls = answer, raises, []

    def run(self, job_id, work):
        self.calls.append((job_id, work))
        if self.raises is not None:
            raise self.raises
        return self.answer


@pytest.fixture
def worker(tmp_path, monkeypatch):
    app = celery_app.worker_app(Settings(data_dir=tmp_path, riskmap=RiskMapSettings(max_cells=123)))
    runner = FakeRunner()
    monkeypatch.setattr(app.resources, "runner", lambda: runner)
    yield app, runner
    app.resources.close()


def test_the_task_runs_the_job_through_the_runner_and_returns_its_key(worker, tmp_path):
    app, runner = worker
    task = app.tasks[riskmap_tasks.TASK_NAME]
    assert task.acks_late and task.reject_on_worker_lost
    assert task.apply(args=["abc"]).get() == "the-key"
    job_id, work = runner.calls[0]
    assert job_id == "abc" and isinstance(work, RiskMapWork)
    assert work.limits.max_cells == 123 and work.repo.root == tmp_path / "riskmaps"


def test_a_job_that_cannot_run_yet_is_retried_after_the_countdown():
    from app.navigator.runner import RetryLater

    class Task:
        name = "t"

        def retry(self, countdown, max_retries, exc):
            self.asked = (countdown, max_retries, exc)
            return RuntimeError("retry")

    task = Task()

    def busy(job_id):
        raise RetryLater("a live worker has it", 5.0)

    with pytest.raises(RuntimeError, match="retry"):
        celery_app.retrying(task, busy, "j1")
    assert task.asked[:2] == (5.0, celery_app.MAX_RETRIES)
    assert celery_app.retrying(task, lambda j: j + "!", "j2") == "j2!"


def test_the_task_body_is_a_few_lines():
    body = inspect.getsource(riskmap_tasks.build_riskmap.run).split('"""')[-1]
    assert len([line for line in body.splitlines() if line.strip()]) <= 4
